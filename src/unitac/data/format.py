"""The UniTac dataset format: constants, column names and per-episode metadata.

A dataset is a folder::

    DIR/dataset.json            metadata (schema version, robot, joints, units, markers, ...)
    DIR/manifest.json           the collector's record of finished recordings (resume)
    DIR/episodes/<key>.parquet  one file per recording (episode)

Episode columns (one column per joint, so plain pandas reads a flat table; see docs/dataset.md):
``t``, ``q.<joint>`` ..., ``tau.<joint>`` ..., ``contact``, ``p_base.x|y|z``, ``f_base.x|y|z``,
``link`` and optional extras ``<name>.<joint>`` (e.g. ``tau_ext_hat_filtered.fr3_joint1``).
The episode's own values (session, configuration, marker, kind, ...) are stored as JSON in the
Parquet key-value metadata under ``unitac.episode``.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

from ..errors import DatasetError

#: bump when a change makes old datasets unreadable by this loader
SCHEMA_VERSION = 1
DATASET_FORMAT = "unitac.dataset"
DATASET_FILE = "dataset.json"
MANIFEST_FILE = "manifest.json"
EPISODES_DIR = "episodes"
EPISODE_SUFFIX = ".parquet"
#: key of the episode JSON in the Parquet key-value metadata
EPISODE_META_KEY = b"unitac.episode"

EpisodeKind = Literal["marker", "no_contact", "point"]
#: integer codes of episode kinds in the files (`LabeledFrames.kind` holds the names)
KIND_CODES: dict[str, int] = {"no_contact": 0, "marker": 1, "point": 2}
KIND_NAMES: tuple[str, ...] = ("no_contact", "marker", "point")

UNITS: dict[str, str] = {
    "t": "s",
    "q": "rad (revolute) or m (prismatic)",
    "tau": "Nm (revolute) or N (prismatic); measured joint torque (libfranka tau_J, Spot load)",
    "p_base": "m, robot base frame",
    "f_base": "N, force applied on the robot, robot base frame",
}

XYZ = ("x", "y", "z")


def q_column(joint: str) -> str:
    return f"q.{joint}"


def tau_column(joint: str) -> str:
    return f"tau.{joint}"


def extra_columns(name: str, width: int, joint_names: tuple[str, ...]) -> list[str]:
    """Column names of an extra per-frame signal of `width` values: by joint when it has one per
    joint, else numbered."""
    if width == len(joint_names):
        return [f"{name}.{j}" for j in joint_names]
    return [f"{name}.{k}" for k in range(width)]


def episode_key(configuration: int, kind: str, index: int | None) -> str:
    """File stem of an episode: ``c0003_none``, ``c0003_m017``, ``c0003_p002``."""
    if kind == "no_contact":
        return f"c{configuration:04d}_none"
    if kind == "marker":
        return f"c{configuration:04d}_m{int(index or 0):03d}"
    if kind == "point":
        return f"c{configuration:04d}_p{int(index or 0):03d}"
    raise DatasetError(
        f"unknown episode kind {kind!r}; valid kinds: {', '.join(KIND_NAMES)}", field="kind"
    )


@dataclass(frozen=True)
class EpisodeInfo:
    """What one episode is (stored as JSON in its Parquet file).

    file: path relative to the dataset folder; kind: ``marker`` (touch at marker ``marker_id``),
    ``no_contact`` (robot still, untouched) or ``point`` (touch at a random non-marker surface
    point ``target``); target: for ``marker``/``point``, the touched point as
    ``{"link", "p_link", "normal_link", "region"}`` in the link frame [m]; rate_hz: sample rate
    [Hz]; episode_seed: seed of the recording (sim); extra: names of extra signals and widths.
    """

    file: str
    key: str
    session: str
    configuration: int
    kind: EpisodeKind
    marker_id: int | None
    point_index: int | None
    instance: int
    n_frames: int
    rate_hz: float
    episode_seed: int
    target: dict[str, Any] | None = None
    extra: dict[str, int] = field(default_factory=dict)
    recorded_at: str = ""

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @staticmethod
    def from_json(doc: Any, *, path: str) -> EpisodeInfo:
        if not isinstance(doc, dict):
            raise DatasetError(
                "episode metadata is not a JSON object", path=path, field="unitac.episode"
            )
        required = (
            "key",
            "session",
            "configuration",
            "kind",
            "marker_id",
            "instance",
            "n_frames",
            "rate_hz",
        )
        for k in required:
            if k not in doc:
                raise DatasetError(
                    f"episode metadata lacks {k!r} (needs {', '.join(required)})",
                    path=path,
                    field="unitac.episode",
                )
        kind = doc["kind"]
        if kind not in KIND_CODES:
            raise DatasetError(
                f"kind {kind!r} is not one of {', '.join(KIND_NAMES)}", path=path, field="kind"
            )
        mid = doc["marker_id"]
        if kind == "marker" and not isinstance(mid, int):
            raise DatasetError(
                f"a marker episode needs an integer marker_id, got {mid!r}",
                path=path,
                field="marker_id",
            )
        if kind != "marker" and mid is not None:
            raise DatasetError(
                f"a {kind} episode must have marker_id null, got {mid!r}",
                path=path,
                field="marker_id",
            )
        return EpisodeInfo(
            file=str(doc.get("file", path)),
            key=str(doc["key"]),
            session=str(doc["session"]),
            configuration=int(doc["configuration"]),
            kind=kind,
            marker_id=None if mid is None else int(mid),
            point_index=None if doc.get("point_index") is None else int(doc["point_index"]),
            instance=int(doc["instance"]),
            n_frames=int(doc["n_frames"]),
            rate_hz=float(doc["rate_hz"]),
            episode_seed=int(doc.get("episode_seed", 0)),
            target=doc.get("target"),
            extra={str(k): int(v) for k, v in dict(doc.get("extra") or {}).items()},
            recorded_at=str(doc.get("recorded_at", "")),
        )


def encode_episode_meta(info: EpisodeInfo) -> bytes:
    return json.dumps(info.to_json(), sort_keys=True).encode()
