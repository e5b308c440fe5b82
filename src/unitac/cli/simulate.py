"""``unitac simulate``: one simulated recording (a touch at a marker, or none), written to a file.

    unitac simulate --robot fr3 --duration 3 --configuration 2 --marker 4 --out touch.npz
    unitac simulate --robot spot_arm --marker none --out still.parquet

Markers come from ``--markers FILE`` (``unitac markers``), else the built-in paper layout when
this build has one, else ``--marker N`` is the N-th of a seeded sample of surface points.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from ..errors import ConfigError, UnknownNameError
from ..robots.markers import MarkerSet
from ..robots.model import RobotModel
from ..types import EpisodeArrays, SurfacePoint
from ._common import add_robot_args, add_sensor_arg, load_markers, print_sensor, robot_from_args


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "simulate",
        help="record one simulated touch (or no touch) to a .npz or .parquet file",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_robot_args(p)
    add_sensor_arg(p)
    p.add_argument(
        "--duration", type=float, default=3.0, metavar="S", help="recording length [s] (default 3)"
    )
    p.add_argument(
        "--configuration",
        type=int,
        default=0,
        metavar="K",
        help="posture index (-1: home; default 0)",
    )
    p.add_argument(
        "--marker", default="0", metavar="ID|none", help="marker to touch, or 'none' (default 0)"
    )
    p.add_argument("--markers", metavar="FILE", help="marker file from `unitac markers`")
    p.add_argument("--seed", type=int, default=0, help="session seed (default 0)")
    p.add_argument("--instance", type=int, default=0, help="robot instance (default 0)")
    p.add_argument(
        "--episode-seed", type=int, default=0, help="seed of this recording's touches (default 0)"
    )
    p.add_argument(
        "--rate",
        type=float,
        default=None,
        metavar="HZ",
        help="sensor rate (default FR3 30, Spot 60)",
    )
    p.add_argument(
        "--no-noise", action="store_true", help="ideal sensors (no noise, offsets, drift)"
    )
    p.add_argument("--out", metavar="FILE", help="write the recording: .npz or .parquet")
    p.set_defaults(func=run)


def _marker_point(
    args: argparse.Namespace, robot: RobotModel
) -> tuple[int | None, SurfacePoint | None]:
    if str(args.marker).lower() == "none":
        return None, None
    try:
        mid = int(args.marker)
    except ValueError:
        raise ConfigError(
            f"--marker must be an integer id or 'none', got {args.marker!r}"
        ) from None
    if args.markers:
        ms = load_markers(args.markers, robot)
        return mid, ms.by_id(mid).point
    try:
        from ..robots.layouts import (  # type: ignore[import-not-found,unused-ignore]
            NoPaperLayoutError,
            paper_layout,
        )
    except ImportError:
        pass
    else:
        try:
            layout: MarkerSet = paper_layout(robot)
        except NoPaperLayoutError as e:
            raise ConfigError(f"{e}, then pass --markers markers.json (or --marker none)") from None
        return mid, layout.by_id(mid).point
    if mid < 0 or mid >= 200:
        raise UnknownNameError("marker", str(mid), ["0..199 (seeded surface samples)"])
    pts = robot.sample_surface(mid + 1, rng=np.random.default_rng(0))
    return mid, pts[mid]


def write_episode_file(
    path: Path,
    ep: EpisodeArrays,
    joint_names: tuple[str, ...],
    meta: dict[str, object],
    *,
    suffix: str | None = None,
) -> None:
    """A recording as .npz (plain arrays, no pickles) or .parquet (one row per frame); the
    format follows `suffix` (default: the path's)."""
    suffix = (suffix or path.suffix).lower()
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".npz":
        arrays: dict[str, np.ndarray] = {
            "t": ep.t,
            "q": ep.q,
            "tau": ep.tau,
            "contact": ep.contact,
            "p_base": ep.p_base,
            "f_base": ep.f_base,
            "joint_names": np.array(joint_names),
            "link": np.array(ep.link or ""),
            "metadata": np.array(json.dumps(meta)),
        }
        arrays.update({f"extra.{k}": v for k, v in ep.extra.items()})
        with open(path, "wb") as fh:  # a file object: savez would add ".npz" to a temp name
            np.savez(fh, **arrays)  # type: ignore[arg-type]
        return
    if suffix == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        cols: dict[str, object] = {"t": ep.t}
        for k, j in enumerate(joint_names):
            cols[f"q.{j}"] = ep.q[:, k]
        for k, j in enumerate(joint_names):
            cols[f"tau.{j}"] = ep.tau[:, k]
        cols["contact"] = ep.contact
        for name, arr in (("p_base", ep.p_base), ("f_base", ep.f_base), *ep.extra.items()):
            for k in range(arr.shape[1]):
                cols[f"{name}.{'xyz'[k] if arr.shape[1] == 3 else k}"] = arr[:, k]
        table = pa.table(cols).replace_schema_metadata(
            {"unitac.simulate": json.dumps({**meta, "link": ep.link})}
        )
        pq.write_table(table, path)
        return
    raise ConfigError(f"--out {str(path)!r}: the file must end in .npz or .parquet")


def _is_recording(path: Path) -> bool:
    """Whether `path` is a recording `unitac simulate` wrote (so it may be replaced)."""
    try:
        if path.suffix.lower() == ".npz":
            with np.load(path, allow_pickle=False) as z:
                return {"metadata", "joint_names", "tau"} <= set(z.files)
        import pyarrow.parquet as pq

        meta = pq.read_schema(path).metadata or {}
        return b"unitac.simulate" in meta
    except Exception:  # unreadable: not ours
        return False


def run(args: argparse.Namespace) -> int:
    from ..sources.sim import SimSource
    from .collect import check_sizes

    check_sizes(args)
    if args.out:
        from ..data.outputs import check_output_file

        if Path(args.out).is_dir():
            raise ConfigError(
                "is a folder; a simulated recording is one file (NAME.npz or NAME.parquet)",
                path=str(args.out),
                field="--out",
            )
        if Path(args.out).suffix.lower() not in (".npz", ".parquet"):
            raise ConfigError(f"--out {args.out!r}: the file must end in .npz or .parquet")
        check_output_file(args.out, kind="a simulated recording", is_ours=_is_recording)
    robot = robot_from_args(args)
    marker_id, point = _marker_point(args, robot)
    print_sensor(robot)
    t0 = time.perf_counter()
    sim = SimSource(
        robot, rate_hz=args.rate, seed=args.seed, instance=args.instance, noise=not args.no_noise
    )
    sim.set_configuration(args.configuration)
    t1 = time.perf_counter()
    ep = sim.record(args.duration, target=point, episode_seed=args.episode_seed)
    t2 = time.perf_counter()
    meta = {
        **sim.metadata(),
        "marker_id": marker_id,
        "episode_seed": args.episode_seed,
        "duration_s": args.duration,
    }
    c = ep.contact
    print(
        f"robot {robot.name}, configuration {args.configuration}, "
        f"instance {args.instance}, seed {args.seed}"
    )
    print(
        f"  {len(ep)} frames at {sim.rate_hz:g} Hz ({args.duration:g} s), "
        f"physics step {sim.dt * 1000:.3f} ms"
    )
    if point is not None:
        mag = np.linalg.norm(ep.f_base[c], axis=1) if c.any() else np.zeros(1)
        print(
            f"  marker {marker_id} on {point.link} ({point.region}): "
            f"contact in {c.mean() * 100:.0f} % of frames, "
            f"peak force {mag.max():.1f} N"
        )
    else:
        print("  no touch")
    dtau = np.abs(ep.tau - ep.tau[0]).max(axis=0)
    k = int(np.argmax(dtau))
    print(f"  largest torque change {dtau[k]:.3f} Nm at {robot.joint_names[k]}")
    print(
        f"  settle {t1 - t0:.2f} s, record {t2 - t1:.2f} s wall "
        f"({args.duration / max(t2 - t1, 1e-9):.0f}x real time)"
    )
    if args.out:
        from ..data.outputs import replace_output_file

        out = Path(args.out)
        replace_output_file(
            out,
            kind="a simulated recording",
            is_ours=_is_recording,
            write=lambda tmp: write_episode_file(
                tmp, ep, robot.joint_names, meta, suffix=out.suffix
            ),
        )
        print(f"  wrote {args.out}")
    return 0
