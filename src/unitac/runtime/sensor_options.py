"""`SensorOptions`: how a `TouchSensor` filters, tares and reports, validated once.

`TouchSensor(...)` and `TouchSensor.from_bundle(...)` take the same options, either as one
``options=SensorOptions(...)`` or as keywords (``filter=``, ``tare_s=``, ...: `SensorOptionKw`),
which override the fields of ``options``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypedDict

from ..errors import ConfigError
from .events import EventConfig
from .filters import FilterConfig


@dataclass(frozen=True)
class SensorOptions:
    """Options of a live touch sensor.

    filter: `EmaWindow` (the paper's; None: that), `EmaReset`, `OneEuro` or `NoFilter`;
    events: thresholds and dwells of the touch events (None: the defaults); snap: report the
    nearest surface point as ``p_contact`` instead of the filtered network point (None: the
    bundle's ``projection`` with `TouchSensor.from_bundle`, else off); tare_s: window [s] of
    the tare captured from the stream (no estimates then; the robot must not be touched);
    tare_steady: a tare window is kept only if its drift (the means of its two halves apart,
    RMS over joints in units of the torque noise: the detector's sigma, else the window's own
    per-joint std) is at most this many times what white noise gives, sqrt(4 / frames);
    otherwise it slides on by half a window (None: keep the first window; see `Tare`);
    tare_max_s: after this long [s] the latest window is kept anyway; retare_settle_s,
    retare_settle_max_s: window and longest wait [s] of the tare after a motion of the robot
    (`TouchSensor.retare_settled`: the stance settles for seconds); retare_move: tare again
    when a joint moved more than this [rad] since the tare (a recording's next posture; None:
    never); rest_track_s: time constant [s] with which the tare follows the rest torques
    between touches (after `rest_quiet_s` [s] without contact or motion; see `RestTracker`:
    a standing robot's rest torques creep; None, the default: the tare stays as taken, since
    on the react scenarios following it measured no better, docs/behaviors.md);
    tare_refresh_s: take the tare again from every still, untouched window of this length [s],
    after `tare_refresh_quiet_s` [s] of rest and kept after a further `tare_refresh_guard_s`
    [s] of rest, if its drift is at most `tare_refresh_steady` times the white-noise value,
    moving the tare by at most `tare_refresh_rate` [Nm/s] times the time since it last changed
    (a light touch the detector misses is a step, a stance's creep is slow; see
    `TareRefresh`: a stance keeps creeping long after a body motion; None, the default: off;
    `unitac react --tare-refresh S` turns it on, see
    `unitac.behaviors.scenario.REACT_REFRESH_S`); cache_tol:
    posture-cache tolerance [rad]; backend: ``auto``, ``c`` or ``numpy``.
    """

    filter: FilterConfig | None = None
    events: EventConfig | None = None
    snap: bool | None = None
    tare_s: float = 0.5
    tare_steady: float | None = 1.5
    tare_max_s: float = 5.0
    retare_settle_s: float = 1.0
    retare_settle_max_s: float = 8.0
    retare_move: float | None = None
    rest_track_s: float | None = None
    rest_quiet_s: float = 0.3
    tare_refresh_s: float | None = None
    tare_refresh_quiet_s: float = 0.3
    tare_refresh_guard_s: float = 0.3
    tare_refresh_steady: float = 2.0
    tare_refresh_rate: float = 0.15
    cache_tol: float = 0.01
    backend: str = "auto"

    def __post_init__(self) -> None:
        if not self.cache_tol > 0:
            raise ConfigError(f"cache_tol={self.cache_tol} must be > 0 [rad]", field="cache_tol")
        if self.tare_steady is not None and not self.tare_steady > 0:
            raise ConfigError(
                f"tare_steady={self.tare_steady} must be > 0 (times the white-noise drift) or None",
                field="tare_steady",
            )
        if not self.tare_max_s >= float(self.tare_s):
            raise ConfigError(
                f"tare_max_s={self.tare_max_s} must be >= tare_s={float(self.tare_s)} [s]",
                field="tare_max_s",
            )
        if not self.retare_settle_s > 0:
            raise ConfigError(
                f"retare_settle_s={self.retare_settle_s} must be > 0 [s]", field="retare_settle_s"
            )
        if not self.retare_settle_max_s >= self.retare_settle_s:
            raise ConfigError(
                f"retare_settle_max_s={self.retare_settle_max_s} must be >= "
                f"retare_settle_s={self.retare_settle_s} [s]",
                field="retare_settle_max_s",
            )
        if self.rest_track_s is not None and not self.rest_track_s > 0:
            raise ConfigError(
                f"rest_track_s={self.rest_track_s} must be > 0 [s] or None (off)",
                field="rest_track_s",
            )
        if not self.rest_quiet_s >= 0:
            raise ConfigError(
                f"rest_quiet_s={self.rest_quiet_s} must be >= 0 [s]", field="rest_quiet_s"
            )
        if self.tare_refresh_s is not None and not self.tare_refresh_s > 0:
            raise ConfigError(
                f"tare_refresh_s={self.tare_refresh_s} must be > 0 [s] or None (off)",
                field="tare_refresh_s",
            )
        for name in ("tare_refresh_quiet_s", "tare_refresh_guard_s"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"{name}={getattr(self, name)} must be >= 0 [s]", field=name)
        if not self.tare_refresh_rate > 0:
            raise ConfigError(
                f"tare_refresh_rate={self.tare_refresh_rate} must be > 0 [Nm/s]",
                field="tare_refresh_rate",
            )
        if not self.tare_refresh_steady > 0:
            raise ConfigError(
                f"tare_refresh_steady={self.tare_refresh_steady} must be > 0 (times the "
                "white-noise drift)",
                field="tare_refresh_steady",
            )
        if self.retare_move is not None and not self.retare_move > self.cache_tol:
            raise ConfigError(
                f"retare_move={self.retare_move} must exceed cache_tol={self.cache_tol} [rad]",
                field="retare_move",
            )


class SensorOptionKw(TypedDict, total=False):
    """The fields of `SensorOptions` as keywords (see there)."""

    filter: FilterConfig | None
    events: EventConfig | None
    snap: bool | None
    tare_s: float
    tare_steady: float | None
    tare_max_s: float
    retare_settle_s: float
    retare_settle_max_s: float
    retare_move: float | None
    rest_track_s: float | None
    rest_quiet_s: float
    tare_refresh_s: float | None
    tare_refresh_quiet_s: float
    tare_refresh_guard_s: float
    tare_refresh_steady: float
    tare_refresh_rate: float
    cache_tol: float
    backend: str
