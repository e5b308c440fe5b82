"""`LabeledFrames`: every frame of one or more datasets as flat (N, ...) arrays, the one frame
type of the project.

The loader (`unitac.data.load_dataset(...).arrays()`, `load_datasets`, `merge`) returns it, and
training, evaluation and the splits (``unitac.models``) work on it. Tests and synthetic data
build it directly or from plain columns (`LabeledFrames.from_arrays`, a mapping of arrays that
may carry the integer kind and link codes of the Parquet files).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import DatasetError
from ..types import FloatArray
from .format import EpisodeInfo

IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: episode kinds, as the collector writes them
KINDS: tuple[str, ...] = ("marker", "no_contact", "point")
#: int8 kind codes of the files (``unitac.data.KIND_CODES``): 0 no_contact, 1 marker, 2 point
KIND_CODE_NAMES: tuple[str, ...] = ("no_contact", "marker", "point")

#: the fields with one entry per frame (what `subset` and `concat` cut and join)
PER_FRAME: tuple[str, ...] = (
    "q",
    "tau",
    "contact",
    "p_base",
    "marker",
    "configuration",
    "episode",
    "instance",
    "kind",
    "t",
    "link",
    "region",
    "f_base",
    "session",
)
#: defaults of `LabeledFrames.f_base` / `session` meaning "not given" (replaced by NaN / "")
_NO_FORCE: FloatArray = np.empty((0, 3))
_NO_SESSION: NDArray[np.str_] = np.empty(0, dtype=str)
_NEEDED = "q, tau, contact, p_base, marker, configuration, episode, instance, kind"


@dataclass(frozen=True)
class LabeledFrames:
    """N frames of one robot, joints in the robot's declared order.

    q: (N, n) [rad]; tau: (N, n) measured joint torques [Nm]; contact: (N,) True where a touch
    is applied; p_base: (N, 3) contact point in the robot base frame [m], NaN without contact;
    marker: (N,) the episode's target marker id on *every* frame of a marker episode (ramp-in
    and -out frames too; combine with `contact`), -1 for no-contact and point episodes;
    configuration: (N,) posture index; episode: (N,) recording index (into `episodes` when
    the frames come from files); instance: (N,) robot instance; kind: (N,) episode kind
    ("marker", "no_contact", "point"); t: (N,) time within the episode [s]; link: (N,)
    touched link name, "" without contact; region: (N,) body region of the episode's target
    ("" for no-contact episodes or when unknown); f_base: (N, 3) force applied on the robot,
    base frame [N], NaN where none or unknown (default or None: all NaN); session: (N,) recording
    session name ("" when unknown).

    From files also: joint_names (n,) as the dataset declares them; episodes: the episodes'
    metadata, in the order `episode` indexes; extra: extra signals, name -> (N, k) (NaN in
    episodes that lack them).
    """

    q: FloatArray
    tau: FloatArray
    contact: BoolArray
    p_base: FloatArray
    marker: IntArray
    configuration: IntArray
    episode: IntArray
    instance: IntArray
    kind: NDArray[np.str_]
    t: FloatArray
    link: NDArray[np.str_]
    region: NDArray[np.str_]
    f_base: FloatArray = field(default_factory=lambda: _NO_FORCE)
    session: NDArray[np.str_] = field(default_factory=lambda: _NO_SESSION)
    joint_names: tuple[str, ...] = ()
    episodes: tuple[EpisodeInfo, ...] = ()
    extra: dict[str, FloatArray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n_frames = self.q.shape[0]
        if self.f_base is None or self.f_base is _NO_FORCE:
            object.__setattr__(self, "f_base", np.full((n_frames, 3), np.nan))
        elif np.shape(self.f_base) != (n_frames, 3):
            raise DatasetError(
                f"f_base has shape {np.shape(self.f_base)}, expected ({n_frames}, 3)",
                field="f_base",
            )
        if self.session is None or self.session is _NO_SESSION:
            object.__setattr__(self, "session", np.full(n_frames, "", dtype=str))
        if self.q.ndim != 2 or self.tau.shape != self.q.shape:
            raise DatasetError(
                f"q {self.q.shape} and tau {self.tau.shape} must both be (N, n)", field="tau"
            )
        if self.p_base.shape != (n_frames, 3):
            raise DatasetError(
                f"p_base has shape {self.p_base.shape}, expected ({n_frames}, 3)", field="p_base"
            )
        for f in PER_FRAME:
            a = getattr(self, f)
            if f not in ("q", "tau", "p_base", "f_base") and a.shape != (n_frames,):
                raise DatasetError(f"has shape {a.shape}, expected ({n_frames},)", field=f)
        for name, v in self.extra.items():
            if v.shape[0] != n_frames:
                raise DatasetError(
                    f"has {v.shape[0]} rows, expected {n_frames}", field=f"extra.{name}"
                )
        if self.joint_names and len(self.joint_names) != self.q.shape[1]:
            raise DatasetError(
                f"{len(self.joint_names)} joint names for {self.q.shape[1]} joints",
                field="joint_names",
            )
        bad = set(np.unique(self.kind).tolist()) - set(KINDS)
        if bad:
            raise DatasetError(
                f"unknown kinds {sorted(bad)}; valid kinds: {list(KINDS)}", field="kind"
            )
        if np.any(self.contact & ~np.all(np.isfinite(self.p_base), axis=1)):
            raise DatasetError("contact frames must have a finite contact point", field="p_base")

    def __len__(self) -> int:
        return int(self.q.shape[0])

    @property
    def n_joints(self) -> int:
        return int(self.q.shape[1])

    def subset(self, index: IntArray | BoolArray) -> LabeledFrames:
        """The frames at `index` (integer indices or a boolean mask (N,)); joint names and
        episodes kept (episode indices stay valid)."""
        m = np.asarray(index)
        if m.dtype == bool and m.shape != (len(self),):
            raise DatasetError(f"mask has shape {m.shape}, expected ({len(self)},)", field="mask")
        return replace(
            self,
            **{f: getattr(self, f)[m] for f in PER_FRAME},
            extra={k: v[m] for k, v in self.extra.items()},
        )

    #: the dataset loader's name for `subset`
    select = subset

    def with_(self, **changes: Any) -> LabeledFrames:
        return replace(self, **changes)

    @staticmethod
    def concat(parts: Sequence[LabeledFrames]) -> LabeledFrames:
        """The frames of `parts` one after the other. Episode indices are offset by the
        episodes of the parts before (so they stay unique where parts carry `episodes`);
        an extra signal missing from a part is NaN there; joint names are the first part's."""
        if not parts:
            raise DatasetError("no frames to concatenate")
        episodes, off = [], 0
        for p in parts:
            episodes.append(p.episode + off)
            off += len(p.episodes)
        extra: dict[str, FloatArray] = {}
        for ename in sorted({k for p in parts for k in p.extra}):
            w = next(p.extra[ename].shape[1] for p in parts if ename in p.extra)
            extra[ename] = np.concatenate(
                [
                    p.extra[ename] if ename in p.extra else np.full((len(p), w), np.nan)
                    for p in parts
                ]
            )
        cols = {f: np.concatenate([getattr(p, f) for p in parts]) for f in PER_FRAME}
        cols["episode"] = np.concatenate(episodes)
        return LabeledFrames(
            **cols,
            joint_names=parts[0].joint_names,
            episodes=tuple(e for p in parts for e in p.episodes),
            extra=extra,
        )

    @staticmethod
    def from_arrays(
        arrays: Mapping[str, Any],
        *,
        joint_names: tuple[str, ...] = (),
        episodes: Sequence[EpisodeInfo] = (),
        extra: Mapping[str, FloatArray] | None = None,
    ) -> LabeledFrames:
        """From plain columns: q, tau, contact, p_base, marker, configuration, episode,
        instance, kind (names, or the files' int codes 0..2) and optionally t, f_base,
        session, link (names, or int codes into ``link_names``, -1 for none).

        `episodes`: the episodes that `episode` indexes; each frame's region is its episode
        target's. Raises `DatasetError` naming a missing or malformed field.
        """
        if not isinstance(arrays, Mapping):
            raise DatasetError(
                f"expected a mapping of column name to array, got {type(arrays).__name__}"
            )

        def get(name: str) -> Any:
            if name not in arrays:
                raise DatasetError(f"missing field; need {_NEEDED}", field=name)
            return arrays[name]

        q = np.asarray(get("q"), dtype=np.float64)
        n_frames = q.shape[0]
        kind = _kind_names(np.asarray(get("kind")))
        t = np.asarray(arrays["t"], dtype=np.float64) if "t" in arrays else np.zeros(n_frames)
        link = np.full(n_frames, "", dtype=object)
        if "link" in arrays:
            link = _names(np.asarray(arrays["link"]), lambda: get("link_names"))
        region = np.full(n_frames, "", dtype=object)
        if episodes:
            ep_region = np.array(
                [str(e.target.get("region", "")) if e.target else "" for e in episodes] + [""],
                dtype=object,
            )
            ep = np.asarray(get("episode"), dtype=np.int64)
            region = ep_region[np.where((ep >= 0) & (ep < len(episodes)), ep, -1)]
        f_base = arrays.get("f_base")
        session = arrays.get("session")
        return LabeledFrames(
            q=q,
            tau=np.asarray(get("tau"), dtype=np.float64),
            contact=np.asarray(get("contact"), dtype=bool),
            p_base=np.asarray(get("p_base"), dtype=np.float64),
            marker=np.asarray(get("marker"), dtype=np.int64),
            configuration=np.asarray(get("configuration"), dtype=np.int64),
            episode=np.asarray(get("episode"), dtype=np.int64),
            instance=np.asarray(get("instance"), dtype=np.int64),
            kind=kind,
            t=t,
            link=link.astype(str),
            region=region.astype(str),
            f_base=_NO_FORCE if f_base is None else np.asarray(f_base, dtype=np.float64),
            session=_NO_SESSION if session is None else np.asarray(session).astype(str),
            joint_names=tuple(joint_names),
            episodes=tuple(episodes),
            extra=dict(extra or {}),
        )


def _kind_names(kind: NDArray[Any]) -> NDArray[np.str_]:
    """Kinds as names (N,) from names or the files' int8 codes."""
    if kind.dtype.kind in ("i", "u"):
        if kind.size and (kind.min() < 0 or kind.max() >= len(KIND_CODE_NAMES)):
            raise DatasetError(
                f"kind codes must be 0..{len(KIND_CODE_NAMES) - 1} ({list(KIND_CODE_NAMES)})",
                field="kind",
            )
        kind = np.asarray(KIND_CODE_NAMES)[kind.astype(np.int64)]
    elif kind.dtype.kind not in ("U", "S", "O"):
        raise DatasetError(
            f"expected strings {list(KINDS)} or codes, got dtype {kind.dtype}", field="kind"
        )
    out: NDArray[np.str_] = kind.astype(str)
    return out


def _names(raw: NDArray[Any], names: Any) -> NDArray[np.object_]:
    """Per-frame names (object (N,), "" for none) from names/None or int codes into
    ``names()`` (-1: none)."""
    if raw.dtype.kind in ("i", "u"):
        table = np.array([*names(), ""], dtype=object)
        out: NDArray[np.object_] = table[raw.astype(np.int64)]
        return out
    return np.array(["" if v is None else str(v) for v in raw], dtype=object)
