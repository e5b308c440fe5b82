"""The guided collection protocol: which recordings, in which order, with which seeds.

Per configuration k: one no-contact recording (robot still), then each marker in turn, then
``points`` touches at random surface points that are not markers (for the held-out ``points``
split). Every recording gets a seed derived from the collection seed and its own identity, so
recording it again (resume, ``--redo``) reproduces it in simulation.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..data.format import KIND_CODES, EpisodeKind, episode_key
from ..errors import ConfigError, UnknownNameError
from ..robots.markers import MarkerSet
from ..robots.model import RobotModel
from ..types import Marker, SurfacePoint


@dataclass(frozen=True)
class ProtocolSpec:
    """Sizes of a collection.

    configurations: number of postures; rate_hz: sample rate [Hz]; duration_s: length of each
    recording [s]; points: non-marker touches per configuration.
    """

    name: str
    configurations: int
    rate_hz: float
    duration_s: float
    points: int = 0

    def __post_init__(self) -> None:
        if self.configurations < 1:
            raise ConfigError(f"must be >= 1, got {self.configurations}", field="configurations")
        if not self.rate_hz > 0:
            raise ConfigError(f"must be > 0, got {self.rate_hz}", field="rate_hz")
        if not self.duration_s > 0:
            raise ConfigError(f"must be > 0, got {self.duration_s}", field="duration")
        if self.points < 0:
            raise ConfigError(f"must be >= 0, got {self.points}", field="points")


def _paper_profiles() -> dict[str, ProtocolSpec]:
    """Robot name -> the paper's protocol, for the robots whose profile has a paper setup
    (the sizes and where they come from: `unitac.robots.builtin`)."""
    from ..robots.profile import registered_profile
    from ..robots.registry import builtin_names

    out: dict[str, ProtocolSpec] = {}
    for name in builtin_names():
        prof = registered_profile(name)
        if prof is not None and prof.paper is not None:
            p = prof.paper
            out[name] = ProtocolSpec(
                "paper", configurations=p.configurations, rate_hz=p.rate_hz, duration_s=p.duration_s
            )
    return out


#: robot name -> the paper's protocol (built-in robots the paper used)
PAPER_PROTOCOLS: dict[str, ProtocolSpec] = _paper_profiles()
#: what `--protocol quick` gives (a small smoke collection)
QUICK = {"configurations": 2, "duration_s": 1.0}


def paper_protocol(robot: str | RobotModel) -> ProtocolSpec:
    """The paper's protocol of a robot (by name, or a robot whose profile has a paper setup)."""
    if isinstance(robot, RobotModel):
        paper = robot.profile.paper
        if paper is not None:
            return ProtocolSpec(
                "paper",
                configurations=paper.configurations,
                rate_hz=paper.rate_hz,
                duration_s=paper.duration_s,
            )
        robot = robot.name
    if robot not in PAPER_PROTOCOLS:
        raise UnknownNameError("robot with a paper protocol", robot, PAPER_PROTOCOLS)
    return PAPER_PROTOCOLS[robot]


def paper_markers(robot: RobotModel) -> int | None:
    """How many markers the paper used on this robot, None if the paper did not use it."""
    paper = robot.profile.paper
    return paper.markers if paper is not None else None


def default_rate(robot: RobotModel) -> float:
    """The robot's recording rate: its profile's [Hz] (30 Hz for a robot without one)."""
    return float(robot.profile.rate_hz)


@dataclass(frozen=True)
class Recording:
    """One planned recording.

    target: the touched point (marker's point, or a random non-marker point), None for
    no-contact; episode_seed: seed for the source's recording (toucher, noise).
    """

    key: str
    configuration: int
    kind: EpisodeKind
    marker: Marker | None
    point_index: int | None
    target: SurfacePoint | None
    episode_seed: int

    @property
    def marker_id(self) -> int | None:
        return self.marker.id if self.marker is not None else None

    def describe(self) -> str:
        """One terminal line: what to touch."""
        if self.target is None:
            return f"configuration {self.configuration}: no contact - do not touch the robot"
        p = ", ".join(f"{v:+.3f}" for v in self.target.p_link)
        what = f"marker {self.marker_id}" if self.kind == "marker" else f"point {self.point_index}"
        return (
            f"configuration {self.configuration}: touch {what} on {self.target.link} "
            f"({self.target.region}) at [{p}] m (link frame)"
        )


def episode_seed(seed: int, configuration: int, kind: str, index: int) -> int:
    """Seed of one recording, from the collection seed and the recording's identity."""
    ss = np.random.SeedSequence([int(seed), int(configuration), KIND_CODES[kind], int(index)])
    return int(ss.generate_state(1, dtype=np.uint32)[0])


def sample_points(
    robot: RobotModel,
    n: int,
    *,
    seed: int,
    configuration: int,
    markers: MarkerSet,
    min_distance: float = 0.03,
) -> list[SurfacePoint]:
    """n random surface points for configuration k, at least `min_distance` [m] from every
    marker on the same link (link frame). Deterministic in (seed, configuration).

    Points are drawn from the regions the marker set covers (Spot's paper layout: the body
    sides, top, front, rear and the arm, not the legs): a held-out point tests interpolation
    between markers, not regions the protocol never touched.
    """
    if n == 0:
        return []
    rng = np.random.default_rng([int(seed), int(configuration), 0x706F696E])
    covered = sorted(markers.region_counts())
    regions = covered if all(r in robot.regions for r in covered) else None
    out: list[SurfacePoint] = []
    for _ in range(20):
        for p in robot.sample_surface(2 * n, rng=rng, regions=regions):
            near = any(
                mk.link == p.link
                and float(np.linalg.norm(mk.point.p_link - p.p_link)) < min_distance
                for mk in markers
            )
            if not near:
                out.append(p)
            if len(out) == n:
                return out
    raise ConfigError(
        f"could not place {n} surface points {min_distance} m away from every marker",
        field="points",
    )


def plan_recordings(
    spec: ProtocolSpec,
    markers: MarkerSet,
    *,
    seed: int,
    robot: RobotModel | None = None,
    marker_ids: Sequence[int] | None = None,
) -> list[Recording]:
    """Every recording of the protocol, in protocol order (configuration-major).

    marker_ids: restrict to these markers (default all). robot is needed when spec.points > 0.
    """
    chosen = list(markers.markers)
    if marker_ids is not None:
        for mid in marker_ids:
            markers.by_id(mid)  # raises UnknownNameError naming the valid ids
        chosen = [mk for mk in chosen if mk.id in set(marker_ids)]
    if spec.points and robot is None:
        raise ConfigError("sampling non-marker points needs the robot model", field="points")
    out: list[Recording] = []
    for k in range(spec.configurations):
        out.append(
            Recording(
                episode_key(k, "no_contact", None),
                k,
                "no_contact",
                None,
                None,
                None,
                episode_seed(seed, k, "no_contact", 0),
            )
        )
        for mk in chosen:
            out.append(
                Recording(
                    episode_key(k, "marker", mk.id),
                    k,
                    "marker",
                    mk,
                    None,
                    mk.point,
                    episode_seed(seed, k, "marker", mk.id),
                )
            )
        if spec.points and robot is not None:
            pts = sample_points(robot, spec.points, seed=seed, configuration=k, markers=markers)
            for i, p in enumerate(pts):
                out.append(
                    Recording(
                        episode_key(k, "point", i),
                        k,
                        "point",
                        None,
                        i,
                        p,
                        episode_seed(seed, k, "point", i),
                    )
                )
    return out
