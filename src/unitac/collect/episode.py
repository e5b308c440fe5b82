"""One finished recording as the dataset stores it: its `EpisodeInfo`, and the wall-clock stamp.

Shared by the one-process collection (`unitac.collect.session`) and its worker processes
(`unitac.collect.parallel`), so that both write the very same file for the same recording.
"""

from __future__ import annotations

import os
import time

import numpy as np

from ..data.format import EPISODE_SUFFIX, EPISODES_DIR, EpisodeInfo
from ..errors import ConfigError
from ..types import EpisodeArrays
from .protocol import Recording

#: the reproducible-builds convention: when set (seconds since 1970 UTC), every timestamp this
#: collector writes into episodes is that time, so two runs give byte-identical files
SOURCE_DATE_EPOCH = "SOURCE_DATE_EPOCH"
_STAMP = "%Y-%m-%dT%H:%M:%SZ"


def fixed_recorded_at() -> str | None:
    """The stamp `SOURCE_DATE_EPOCH` asks for (None when it is unset). Raises `ConfigError`
    when it is set but not a whole number of seconds."""
    text = os.environ.get(SOURCE_DATE_EPOCH)
    if text is None or not text.strip():
        return None
    try:
        seconds = int(text.strip())
    except ValueError:
        raise ConfigError(
            f"must be a whole number of seconds since 1970-01-01 UTC, got {text!r}",
            field=SOURCE_DATE_EPOCH,
        ) from None
    return time.strftime(_STAMP, time.gmtime(seconds))


def recorded_at_now(fixed: str | None = None) -> str:
    """UTC wall-clock stamp of an episode written now (`fixed` wins when given)."""
    return fixed if fixed is not None else time.strftime(_STAMP, time.gmtime())


def episode_info(
    rec: Recording,
    arrays: EpisodeArrays,
    *,
    session: str,
    instance: int,
    rate_hz: float,
    recorded_at: str,
) -> EpisodeInfo:
    """The metadata of recording `rec` with its arrays. rate_hz: sample rate [Hz];
    recorded_at: the stamp to store (see `recorded_at_now`)."""
    target = None
    if rec.target is not None:
        target = {
            "link": rec.target.link,
            "p_link": [float(v) for v in rec.target.p_link],
            "normal_link": [float(v) for v in rec.target.normal_link],
            "region": rec.target.region,
        }
    extra = {
        k: int(np.asarray(v).reshape(len(arrays), -1).shape[1]) for k, v in arrays.extra.items()
    }
    return EpisodeInfo(
        file=f"{EPISODES_DIR}/{rec.key}{EPISODE_SUFFIX}",
        key=rec.key,
        session=session,
        configuration=rec.configuration,
        kind=rec.kind,
        marker_id=rec.marker_id,
        point_index=rec.point_index,
        instance=instance,
        n_frames=len(arrays),
        rate_hz=rate_hz,
        episode_seed=rec.episode_seed,
        target=target,
        extra=extra,
        recorded_at=recorded_at,
    )
