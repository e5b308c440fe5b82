"""Labelled frames as the models see them: the tare of every frame and loading training data.

The frame type itself is `unitac.data.LabeledFrames` (re-exported here): the loader returns
it, and training, evaluation and the splits work on it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..data.frames import KIND_CODE_NAMES as KIND_CODE_NAMES
from ..data.frames import KINDS as KINDS
from ..data.frames import LabeledFrames as LabeledFrames
from ..errors import DatasetError
from ..types import FloatArray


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
    return TrainingData(merge(sets), sets[0].robot, sets[0].joint_names, markers, tuple(plist))
