"""Labelled frames as the models see them: flat arrays over every frame of a dataset.

`LabeledFrames` is what training, evaluation and the splits work on. It is built from a
dataset's ``arrays()`` (`from_arrays`, duck-typed, so that any object with the fields of
``unitac.data`` ``FrameArrays`` works) or directly from arrays (tests, synthetic data).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import DatasetError
from ..types import FloatArray

IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: episode kinds, as the collector writes them
KINDS: tuple[str, ...] = ("marker", "no_contact", "point")
#: int8 kind codes of ``unitac.data`` (``KIND_CODES``): 0 no_contact, 1 marker, 2 point
KIND_CODE_NAMES: tuple[str, ...] = ("no_contact", "marker", "point")


@dataclass(frozen=True)
class LabeledFrames:
    """N frames of one robot, joints in the robot's declared order.

    q: (N, n) [rad]; tau: (N, n) measured joint torques [Nm]; contact: (N,) True where a touch
    is applied; p_base: (N, 3) contact point in the robot base frame [m], NaN without contact;
    marker: (N,) marker id, -1 for none (no contact or a non-marker point); configuration: (N,)
    posture index; episode: (N,) recording index; instance: (N,) robot instance; kind: (N,)
    episode kind ("marker", "no_contact", "point"); t: (N,) time within the episode [s];
    link: (N,) touched link name, "" without contact; region: (N,) body region of the
    episode's target ("" for no-contact episodes or when unknown); f_base: (N, 3) force applied
    on the robot, base frame [N], NaN where none or unknown (default: all NaN).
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
    f_base: FloatArray | None = None

    def __post_init__(self) -> None:
        n_frames = self.q.shape[0]
        if self.f_base is None:
            object.__setattr__(self, "f_base", np.full((n_frames, 3), np.nan))
        elif np.shape(self.f_base) != (n_frames, 3):
            raise DatasetError(
                f"f_base has shape {np.shape(self.f_base)}, expected ({n_frames}, 3)",
                field="f_base",
            )
        if self.q.ndim != 2 or self.tau.shape != self.q.shape:
            raise DatasetError(
                f"q {self.q.shape} and tau {self.tau.shape} must both be (N, n)", field="tau"
            )
        if self.p_base.shape != (n_frames, 3):
            raise DatasetError(
                f"p_base has shape {self.p_base.shape}, expected ({n_frames}, 3)", field="p_base"
            )
        for f in (
            "contact",
            "marker",
            "configuration",
            "episode",
            "instance",
            "kind",
            "t",
            "link",
            "region",
        ):
            a = getattr(self, f)
            if a.shape != (n_frames,):
                raise DatasetError(f"has shape {a.shape}, expected ({n_frames},)", field=f)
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

    def subset(self, index: NDArray[np.int64] | BoolArray) -> LabeledFrames:
        """The frames at `index` (integer indices or a boolean mask)."""
        return LabeledFrames(**{f.name: getattr(self, f.name)[index] for f in fields(self)})

    def with_(self, **changes: Any) -> LabeledFrames:
        return replace(self, **changes)

    @staticmethod
    def concat(parts: list[LabeledFrames]) -> LabeledFrames:
        if not parts:
            raise DatasetError("no frames to concatenate")
        return LabeledFrames(
            **{
                f.name: np.concatenate([getattr(p, f.name) for p in parts])
                for f in fields(LabeledFrames)
            }
        )

    @staticmethod
    def from_arrays(arrays: Any) -> LabeledFrames:
        """From a dataset's ``arrays()`` (fields q, tau, contact, p_base, marker, configuration,
        episode, instance, kind and optionally t)."""

        def get(name: str) -> Any:
            if isinstance(arrays, dict):
                if name not in arrays:
                    raise DatasetError(f"missing field; need {_NEEDED}", field=name)
                return arrays[name]
            if not hasattr(arrays, name):
                raise DatasetError(f"missing field; need {_NEEDED}", field=name)
            return getattr(arrays, name)

        q = np.asarray(get("q"), dtype=np.float64)
        n_frames = q.shape[0]
        kind = np.asarray(get("kind"))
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

        def has(name: str) -> bool:
            return (name in arrays) if isinstance(arrays, dict) else hasattr(arrays, name)

        t = np.asarray(get("t"), dtype=np.float64) if has("t") else np.zeros(n_frames)
        link = np.full(n_frames, "", dtype=object)
        if has("link"):
            raw = np.asarray(get("link"))
            if raw.dtype.kind in ("i", "u"):
                names = np.array([*get("link_names"), ""], dtype=object)
                link = names[raw.astype(np.int64)]
            else:
                link = np.array(["" if v is None else str(v) for v in raw], dtype=object)
        region = np.full(n_frames, "", dtype=object)
        episodes = getattr(arrays, "episodes", None) if not isinstance(arrays, dict) else None
        if episodes:
            ep_region = np.array(
                [
                    str(e.target.get("region", "")) if getattr(e, "target", None) else ""
                    for e in episodes
                ]
                + [""],
                dtype=object,
            )
            ep = np.asarray(get("episode"), dtype=np.int64)
            region = ep_region[np.where((ep >= 0) & (ep < len(episodes)), ep, -1)]
        return LabeledFrames(
            q=q,
            tau=np.asarray(get("tau"), dtype=np.float64),
            contact=np.asarray(get("contact"), dtype=bool),
            p_base=np.asarray(get("p_base"), dtype=np.float64),
            marker=np.asarray(get("marker"), dtype=np.int64),
            configuration=np.asarray(get("configuration"), dtype=np.int64),
            episode=np.asarray(get("episode"), dtype=np.int64),
            instance=np.asarray(get("instance"), dtype=np.int64),
            kind=kind.astype(str),
            t=t,
            link=link.astype(str),
            region=region.astype(str),
            f_base=np.asarray(get("f_base"), dtype=np.float64) if has("f_base") else None,
        )


_NEEDED = "q, tau, contact, p_base, marker, configuration, episode, instance, kind"


def rest_torques(frames: LabeledFrames) -> FloatArray:
    """The tare of every frame: the mean torque at rest in the same posture, (N, n) [Nm].

    At rest means the no-contact episode(s) of the same (instance, configuration) — what the
    protocol records first in every posture, and what a live stream captures as its tare. A
    posture without a no-contact episode falls back to the frames of the same episode that
    carry no touch.
    """
    return _rest_mean(frames, frames.tau, strict=True)


def rest_postures(frames: LabeledFrames) -> FloatArray:
    """The posture of every frame's tare, (N, n) [rad]: the mean q of the frames `rest_torques`
    averages (the no-contact episodes of the same instance and configuration, else the
    episode's own frames without a touch)."""
    return _rest_mean(frames, frames.q, strict=False)


def _rest_mean(frames: LabeledFrames, values: FloatArray, *, strict: bool) -> FloatArray:
    """`values` (N, k) averaged over each frame's rest frames (see `rest_torques`). An episode
    of a posture with no no-contact episode and no frame without a touch is refused when
    `strict`, else averaged over all its frames."""
    out = np.full_like(values, np.nan)
    rest = frames.kind == "no_contact"
    keys = frames.instance * 1_000_003 + frames.configuration
    for key in np.unique(keys):
        sel = keys == key
        ref = sel & rest
        if np.any(ref):
            out[sel] = values[ref].mean(axis=0)
            continue
        for ep in np.unique(frames.episode[sel]):
            eps = sel & (frames.episode == ep)
            free = eps & ~frames.contact
            if not np.any(free):
                if strict:
                    raise DatasetError(
                        f"episode {int(ep)} (configuration {int(frames.configuration[eps][0])}) "
                        "has no frame at rest to tare from: record a no-contact episode per "
                        "configuration",
                        field="kind",
                    )
                free = eps
            out[eps] = values[free].mean(axis=0)
    return out


@dataclass(frozen=True)
class TrainingData:
    """Frames of one or more dataset folders of one robot, with the robot name and markers."""

    frames: LabeledFrames
    robot: str
    joint_names: tuple[str, ...]
    markers: Any  # MarkerSet | None
    paths: tuple[str, ...]


def load_training_data(paths: Any) -> TrainingData:
    """Load dataset folders (``unitac.data.load_dataset``) and merge them; they must share the
    robot and joint names (instance 0 and instance 1 of the same robot, for example)."""
    from ..data import load_dataset, merge

    plist = [
        str(p)
        for p in ([paths] if isinstance(paths, (str, bytes)) or hasattr(paths, "is_dir") else paths)
    ]
    if not plist:
        raise DatasetError("give at least one dataset folder (--data DIR)")
    sets = [load_dataset(p) for p in plist]
    robots = {d.robot for d in sets}
    if len(robots) != 1:
        raise DatasetError(
            f"datasets are of different robots {sorted(robots)}; train one robot at a time",
            field="robot",
        )
    markers = next((d.markers for d in sets if d.markers is not None), None)
    fa = merge(sets)
    return TrainingData(
        LabeledFrames.from_arrays(fa), sets[0].robot, sets[0].joint_names, markers, tuple(plist)
    )
