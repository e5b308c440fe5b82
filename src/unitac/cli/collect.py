"""``unitac collect``: the guided data collection, in simulation or on a real robot.

    unitac collect --robot fr3 --source sim --protocol paper --out data/fr3_i0
    unitac collect --robot spot_arm --source spot --hostname 192.168.80.3 --out data/spot

Re-running the same command resumes at the next pending recording; ``--redo MARKER``
re-records one marker (in every configuration, or only ``--configuration K``).
In simulation the configurations are recorded in one worker process per core (``--workers N``),
or on a Ray cluster (``--ray auto|ADDRESS``); the dataset is the same either way.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

from ..collect.parallel import ParallelOptions, default_workers
from ..collect.prompts import (
    AutoOperator,
    CollectionObserver,
    ObserverGroup,
    OperatorInput,
    TerminalObserver,
    TerminalOperator,
)
from ..collect.protocol import QUICK, ProtocolSpec, default_rate, paper_markers, paper_protocol
from ..collect.session import (
    CollectionConfig,
    CollectionSession,
    Recorder,
    SimRecorder,
    StreamRecorder,
    redo_keys,
)
from ..errors import ConfigError, DependencyError, SourceError
from ..robots.markers import MarkerSet
from ..robots.model import RobotModel
from ._common import (
    add_robot_args,
    add_sensor_arg,
    check_marker_links,
    load_markers,
    print_sensor,
    robot_from_args,
)
from ._hardware import add_hardware_args, open_spot, realtime_of

SOURCES = ("sim", "spot", "franka")
PROTOCOLS = ("paper", "quick")


def register(subparsers: Any) -> None:
    p: argparse.ArgumentParser = subparsers.add_parser(
        "collect",
        help="record a touch dataset (simulator or real robot), resumable",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_robot_args(p)
    add_sensor_arg(p)
    p.add_argument("--source", choices=SOURCES, default="sim", help="where joint data comes from")
    p.add_argument(
        "--protocol",
        choices=PROTOCOLS,
        default="paper",
        help="sizes: paper (Spot 50 configurations x 104 markers at 60 Hz, 1.7 s each; FR3 25 x "
        "10 at 30 Hz, 2.6 s each) or quick (2 configurations, 1 s); the options below override",
    )
    p.add_argument("--configurations", type=int, metavar="N", help="number of postures")
    p.add_argument("--duration", type=float, metavar="SECONDS", help="length of each recording")
    p.add_argument("--rate", type=float, metavar="HZ", help="sample rate (default: the protocol's)")
    p.add_argument(
        "--markers",
        metavar="FILE",
        help="marker file from `unitac markers` (default: paper layout)",
    )
    p.add_argument(
        "--only-markers",
        metavar="IDS",
        help="record only these marker ids (comma-separated), e.g. for a short check",
    )
    p.add_argument(
        "--points",
        type=int,
        default=0,
        metavar="N",
        help="also record N touches per configuration at random non-marker surface points "
        "(for the held-out 'points' split)",
    )
    p.add_argument(
        "--instance",
        type=int,
        default=0,
        metavar="K",
        help="robot instance (sim: another robot of the same type)",
    )
    p.add_argument("--seed", type=int, default=0, help="the one seed every recording derives from")
    p.add_argument("--session", default="session0", help="session label stored in every episode")
    p.add_argument("--out", metavar="DIR", help="dataset folder (created, or resumed)")
    p.add_argument("--dry-run", action="store_true", help="walk the protocol, record nothing")
    p.add_argument(
        "--redo",
        action="append",
        default=[],
        metavar="MARKER",
        help="record this marker again (id, or 'none' for the no-contact recordings); repeatable",
    )
    p.add_argument(
        "--configuration", type=int, metavar="K", help="with --redo: only in configuration K"
    )
    p.add_argument("--hostname", help="robot address (spot, franka)")
    add_hardware_args(p)
    p.add_argument(
        "--review", action="store_true", help="real robots: ask keep/redo after each recording"
    )
    p.add_argument(
        "--view",
        action="store_true",
        help="show the collection in the web viewer; on a real robot its record / next / redo "
        "buttons drive the protocol",
    )
    p.add_argument(
        "--view-port", type=int, metavar="PORT", help="viewer port (default: the viewer's)"
    )
    p.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="simulator: record configurations in N worker processes (default: one per core; "
        "real robots and --view: 1); the dataset is the same for any N",
    )
    p.add_argument(
        "--ray",
        metavar="auto|ADDRESS",
        help="simulator: run the configurations on a Ray cluster (pip install 'unitac[ray]'); "
        "auto: the cluster Ray finds (RAY_ADDRESS, or `ray start` here), else a local one",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--quiet", action="store_true", help="do not print every target")
    p.set_defaults(func=run)


#: the largest sizes a collection may ask for (option, bound, unit): far beyond any protocol
#: (the paper: 50 configurations of 1.7 s), small enough to plan in a moment (--configurations
#: 100000000 hung planning, --duration 1e9 ran out of memory)
SIZE_CAPS: tuple[tuple[str, str, float, str], ...] = (
    ("configurations", "--configurations", 10_000, ""),
    ("duration", "--duration", 3600.0, " s"),
    ("points", "--points", 10_000, ""),
)


def check_sizes(args: argparse.Namespace) -> None:
    """One line for a --configurations, --duration or --points beyond `SIZE_CAPS`."""
    for attr, opt, cap, unit in SIZE_CAPS:
        v = getattr(args, attr, None)
        if v is not None and v != v:  # NaN: neither small nor large
            raise ConfigError(f"must be a number (<= {cap:g}{unit}), got {v}", field=opt)
        if v is not None and not v <= cap:
            raise ConfigError(f"must be <= {cap:g}{unit}, got {v:g}", field=opt)


def protocol_from_args(args: argparse.Namespace, robot: RobotModel) -> ProtocolSpec:
    if args.protocol == "paper" and robot.profile.paper is not None:
        spec = paper_protocol(robot)
    elif args.protocol == "paper":
        spec = ProtocolSpec(
            "custom", configurations=25, rate_hz=default_rate(robot), duration_s=2.6
        )
    else:
        spec = ProtocolSpec(
            "quick",
            configurations=int(QUICK["configurations"]),
            rate_hz=default_rate(robot),
            duration_s=float(QUICK["duration_s"]),
        )
    check_sizes(args)
    changes: dict[str, Any] = {}
    if args.configurations is not None:
        changes["configurations"] = args.configurations
    if args.duration is not None:
        changes["duration_s"] = args.duration
    if args.rate is not None:
        changes["rate_hz"] = args.rate
    if args.points:
        changes["points"] = args.points
    return replace(spec, **changes) if changes else spec


def markers_from_args(args: argparse.Namespace, robot: RobotModel) -> MarkerSet:
    if args.markers:
        ms = load_markers(args.markers, robot)
    else:
        try:
            from ..robots.layouts import paper_layout  # type: ignore[import-not-found,unused-ignore]
        except ImportError:
            raise ConfigError(
                "no default marker layout is available in this build; "
                "pass --markers FILE (write one with `unitac markers`)"
            ) from None
        from ..robots.layouts import NoPaperLayoutError

        try:
            ms = paper_layout(robot)
        except NoPaperLayoutError as e:
            raise ConfigError(f"{e}, then pass --markers markers.json") from None
    check_marker_links(ms, robot, path=args.markers, field=None)
    return ms


def parallel_from_args(args: argparse.Namespace) -> ParallelOptions | None:
    """--workers / --ray as options (None: record in this process). Real robots and --view
    record in this process; asking for more there is refused in one line."""
    real = args.source != "sim"
    if args.ray is not None:
        if real:
            raise ConfigError(
                f"--ray runs the simulator on a cluster; --source {args.source} records a real "
                "robot in this process"
            )
        if args.workers is not None:
            raise ConfigError(
                "give --workers or --ray, not both (on Ray the cluster decides how many run at "
                "once)"
            )
        if args.view:
            raise ConfigError("--view shows each recording as it is made: not with --ray")
        if importlib.util.find_spec("ray") is None:
            raise DependencyError("ray", "ray")  # before anything is written
        return ParallelOptions(ray=args.ray)
    if args.workers is not None:
        if args.workers < 1:
            raise ConfigError(f"must be >= 1, got {args.workers}", field="--workers")
        if args.workers > 1 and real:
            raise ConfigError(
                f"--workers {args.workers}: a real robot records one configuration at a time, "
                f"with a person touching it; --source {args.source} takes --workers 1"
            )
        if args.workers > 1 and args.view:
            raise ConfigError(
                f"--workers {args.workers}: --view shows each recording as it is made; use "
                "--workers 1 with it"
            )
        return ParallelOptions(workers=args.workers) if args.workers > 1 else None
    if real or args.view or args.dry_run:
        return None
    n = default_workers()
    return ParallelOptions(workers=n) if n > 1 else None


def make_recorder(args: argparse.Namespace, robot: RobotModel, spec: ProtocolSpec) -> Recorder:
    if args.source == "sim":
        try:
            from ..sources.sim import SimSource  # type: ignore[attr-defined,unused-ignore]
        except ImportError as e:
            raise SourceError(f"the simulator source is not available ({e})") from None
        print_sensor(robot)
        sim = SimSource(robot, rate_hz=spec.rate_hz, seed=args.seed, instance=args.instance)
        return SimRecorder(sim)
    if args.source == "spot":
        if not args.hostname:
            raise ConfigError("--source spot needs --hostname (the robot's address)")
        return StreamRecorder(open_spot(args, robot, args.hostname, spec.rate_hz), robot)
    if args.source == "franka":
        from ..sources.franka import FrankaSource

        if not args.hostname:
            raise ConfigError("--source franka needs --hostname (the robot's address)")
        src = FrankaSource(
            robot,
            hostname=args.hostname,
            rate_hz=spec.rate_hz,
            realtime=realtime_of(args, moving=False),
        )
        return StreamRecorder(src, robot)
    raise ConfigError(f"--source {args.source!r}; valid: {', '.join(SOURCES)}")


def check_dry_run_out(session: CollectionSession) -> None:
    """A dry run's ``--out``: refuse, writing nothing, what the real run would refuse (a file,
    another tool's folder or episodes, a collection of another robot or other parameters)."""
    from ..data.format import MANIFEST_FILE
    from ..data.loader import episode_files
    from ..data.manifest import Manifest
    from ..data.outputs import check_output_dir
    from ..errors import OutputFolderError

    out = Path(session.config.out)
    if not check_output_dir(out, kind="dataset") and not out.is_dir():
        return
    if not (out / MANIFEST_FILE).exists():
        if episode_files(out):
            raise OutputFolderError(
                f"holds episodes but no {MANIFEST_FILE}, so `unitac collect` did not write "
                "them; refusing to record into it (collect into another --out)",
                path=str(out),
            )
        return
    fp = session.config.fingerprint(session.robot, session.rate_hz)
    if session.config.source != "sim":  # a real robot's rate is known once it is connected
        fp["rate_hz"] = Manifest.load(out / MANIFEST_FILE).fingerprint.get("rate_hz")
    Manifest.check(out, fp)


def run(args: argparse.Namespace) -> int:
    robot = robot_from_args(args)
    spec = protocol_from_args(args, robot)
    markers = markers_from_args(args, robot)
    only = None
    if args.only_markers:
        try:
            only = tuple(int(x) for x in args.only_markers.split(",") if x.strip())
        except ValueError:
            raise ConfigError(
                f"--only-markers {args.only_markers!r} must be comma-separated ids"
            ) from None
    if args.instance < 0:
        raise ConfigError(
            f"must be >= 0 (0: the nominal robot), got {args.instance}", field="--instance"
        )
    if args.configuration is not None and not args.redo:
        raise ConfigError("--configuration K only applies with --redo MARKER")
    if not args.out and not args.dry_run:
        raise ConfigError("give --out DIR (the dataset folder), or --dry-run")
    parallel = parallel_from_args(args)
    n_paper = paper_markers(robot)
    if args.protocol == "paper" and n_paper is not None and len(markers) != n_paper:
        print(
            f"note: {len(markers)} markers; the paper used {n_paper} on {robot.name}",
            file=sys.stderr,
        )
    config = CollectionConfig(
        out=Path(args.out or "."),
        spec=spec,
        markers=markers,
        seed=args.seed,
        instance=args.instance,
        session=args.session,
        source=args.source,
        marker_ids=only,
    )
    observer: CollectionObserver = TerminalObserver(
        progress=not args.no_progress, verbose=not args.quiet
    )
    real = args.source != "sim"
    operator: OperatorInput = TerminalOperator(review_each=args.review) if real else AutoOperator()
    viewer: Any = None
    if args.view:
        from ..collect.viewer_link import ViewerObserver, ViewerOperator
        from ..viewer import Viewer

        kw = {"port": args.view_port} if args.view_port is not None else {}
        viewer = Viewer(robot, markers=markers, mode="collect", **kw)
        print(f"viewer: {viewer.url}", flush=True)
        observer = ObserverGroup([observer, ViewerObserver(viewer)])
        operator = ViewerOperator(viewer, real=real, review=args.review)
    recorder = None if args.dry_run else make_recorder(args, robot, spec)
    try:
        session = CollectionSession(robot, recorder, config, observer=observer, operator=operator)
        if args.dry_run and args.out:
            check_dry_run_out(session)
        redo: list[str] = []
        for m in args.redo:
            redo += redo_keys(session.recordings, m, args.configuration)
        summary = session.run(
            dry_run=args.dry_run,
            redo=redo,
            run_info={"command": " ".join(sys.argv)},
            parallel=parallel,
        )
    finally:
        if recorder is not None:
            recorder.close()
        if viewer is not None:
            viewer.close()
    return 0 if not summary.quit else 1
