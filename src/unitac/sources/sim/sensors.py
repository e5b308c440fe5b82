"""Joint-sensor models: what a robot's position and torque sensors do to the true values.

A `SensorModel` holds the parameters (documented with their sources in ``docs/sim.md``); a
`SensorState` applies them for one session: white noise, a load-proportional noise, quantisation,
a per-instance gain and offset, a per-session offset, a slow drift (Ornstein-Uhlenbeck process)
and, for positions, encoder noise and quantisation. Latency is applied by the simulator (it
samples the physics ``latency_s`` before each frame's timestamp).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ..._parse import read_text
from ...errors import ConfigError
from ...robots.profile import SENSOR_PRESETS, RobotProfile
from ...types import FloatArray

TorqueSite = Literal["link", "motor"]


#: upper bounds of plausible sensor figures (field, bound, unit): far above any real joint
#: sensor, low enough that the simulator's arithmetic stays finite (1e300 Nm overflowed)
_CAPS: tuple[tuple[str, float, str], ...] = (
    ("tau_noise", 1e3, "Nm"),
    ("tau_noise_rel", 1.0, "(fraction)"),
    ("tau_resolution", 1e3, "Nm"),
    ("tau_gain_instance", 1.0, "(fraction)"),
    ("tau_offset_instance", 1e3, "Nm"),
    ("tau_offset_session", 1e3, "Nm"),
    ("tau_drift", 1e3, "Nm"),
    ("tau_drift_time", 1e9, "s"),
    ("q_noise", 1.0, "rad"),
    ("q_resolution", 1.0, "rad"),
    ("q_offset_instance", 1.0, "rad"),
    ("latency_s", 1.0, "s"),
)


@dataclass(frozen=True)
class SensorModel:
    """Parameters of a robot's joint sensors. All torques [Nm], angles [rad], times [s].

    tau_noise: white noise on each torque sample, RMS [Nm].
    tau_noise_rel: extra white noise proportional to |tau| (current-estimate ripple), RMS fraction.
    tau_resolution: quantisation step of reported torques [Nm] (0: none).
    tau_gain_instance: per-instance gain error, standard deviation (fraction, e.g. 0.01 = 1 %).
    tau_offset_instance: per-instance constant offset, standard deviation [Nm] (absolute accuracy).
    tau_offset_session: per-session offset, standard deviation [Nm] (repeatability between
        power cycles / sessions).
    tau_drift: stationary standard deviation of the slow drift [Nm]; tau_drift_time: its time
        constant [s] (thermal drift).
    q_noise: encoder noise, RMS [rad]; q_resolution: encoder quantisation step [rad] (0: none);
    q_offset_instance: per-instance calibration offset, standard deviation [rad].
    latency_s: age of a sample when it is reported [s].
    torque_site: ``"link"``: link-side torque sensor (FR3 ``tau_J``: motor torque minus joint
        friction and rotor inertia); ``"motor"``: actuator torque estimate (Spot ``load``).
    """

    name: str
    tau_noise: float
    tau_noise_rel: float
    tau_resolution: float
    tau_gain_instance: float
    tau_offset_instance: float
    tau_offset_session: float
    tau_drift: float
    tau_drift_time: float
    q_noise: float
    q_resolution: float
    q_offset_instance: float
    latency_s: float
    torque_site: TorqueSite = "link"

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and (not math.isfinite(v) or v < 0.0):
                raise ConfigError(
                    f"sensor model {self.name!r}: {f.name} must be a finite value >= 0, got {v}"
                )
        for name, cap, unit in _CAPS:
            v = getattr(self, name)
            if v > cap:
                raise ConfigError(
                    f"sensor model {self.name!r}: {name} must be <= {cap:g} {unit}, got {v:g} "
                    "(not a joint sensor's figure)"
                )
        if self.tau_drift_time <= 0.0:
            raise ConfigError(
                f"sensor model {self.name!r}: tau_drift_time must be > 0 s, "
                f"got {self.tau_drift_time}"
            )
        if self.torque_site not in ("link", "motor"):
            raise ConfigError(
                f"sensor model {self.name!r}: torque_site must be one of [link, motor], "
                f"got {self.torque_site!r}"
            )

    # -- presets -------------------------------------------------------------------------------
    @staticmethod
    def franka() -> SensorModel:
        """FR3 link-side torque sensors and encoders (datasheet figures, see docs/sim.md)."""
        return SensorModel(
            name="franka_fr3",
            tau_noise=0.005,
            tau_noise_rel=0.0,
            tau_resolution=0.02,
            tau_gain_instance=0.01,
            tau_offset_instance=0.075,
            tau_offset_session=0.025,
            tau_drift=0.02,
            tau_drift_time=600.0,
            q_noise=5e-5,
            q_resolution=0.0,
            q_offset_instance=2e-4,
            latency_s=0.001,
            torque_site="link",
        )

    @staticmethod
    def spot() -> SensorModel:
        """Spot joint ``load`` (motor-current torque estimate) and motor encoders (docs/sim.md)."""
        return SensorModel(
            name="spot_load",
            tau_noise=0.15,
            tau_noise_rel=0.01,
            tau_resolution=0.0,
            tau_gain_instance=0.04,
            tau_offset_instance=0.3,
            tau_offset_session=0.2,
            tau_drift=0.15,
            tau_drift_time=300.0,
            q_noise=3e-4,
            q_resolution=0.0,
            q_offset_instance=1e-3,
            latency_s=0.012,
            torque_site="motor",
        )

    @staticmethod
    def from_choice(choice: str) -> SensorModel:
        """A sensor model by choice: ``franka``, ``spot``, ``ideal`` (Franka figures without any
        error) or a JSON / YAML file with the fields of `SensorModel` (``name`` optional)."""
        if choice == "franka":
            return SensorModel.franka()
        if choice == "spot":
            return SensorModel.spot()
        if choice == "ideal":
            return dataclasses.replace(SensorModel.franka().ideal(), name="ideal")
        return sensor_model_file(choice)

    @staticmethod
    def for_profile(profile: RobotProfile) -> SensorModel:
        """The sensor model a robot's profile names (a file's recorded fields when it has
        them: the file itself may be on another machine)."""
        if profile.sensor_params is not None:
            try:
                return SensorModel(**dict(profile.sensor_params))
            except TypeError as e:
                raise ConfigError(
                    f"robot profile {profile.name!r}: sensor_params do not fit SensorModel ({e})"
                ) from None
        return SensorModel.from_choice(profile.sensor)

    def ideal(self) -> SensorModel:
        """The same sensor without any error (noise, quantisation, offsets, gain, drift); the
        latency and torque site are kept."""
        return dataclasses.replace(
            self,
            name=f"{self.name}_ideal",
            tau_noise=0.0,
            tau_noise_rel=0.0,
            tau_resolution=0.0,
            tau_gain_instance=0.0,
            tau_offset_instance=0.0,
            tau_offset_session=0.0,
            tau_drift=0.0,
            q_noise=0.0,
            q_resolution=0.0,
            q_offset_instance=0.0,
        )

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def noise_level(self, tau_abs: FloatArray | float = 0.0) -> FloatArray:
        """Standard deviation of the total torque error of one sample, excluding the instance
        gain error (which scales with the torque) [Nm]. tau_abs: |tau| to size the load term."""
        t = np.asarray(tau_abs, dtype=np.float64)
        var = (
            self.tau_noise**2
            + (self.tau_noise_rel * t) ** 2
            + self.tau_resolution**2 / 12.0
            + self.tau_offset_instance**2
            + self.tau_offset_session**2
            + self.tau_drift**2
        )
        out: FloatArray = np.sqrt(var)
        return out


@dataclass(frozen=True)
class SensorInstance:
    """Per-instance sensor errors of one robot, (n,) each: tau gain (1 + error), tau offset [Nm],
    q calibration offset [rad]."""

    tau_gain: FloatArray
    tau_offset: FloatArray
    q_offset: FloatArray

    @staticmethod
    def draw(model: SensorModel, n: int, rng: np.random.Generator) -> SensorInstance:
        # Truncated at 2 sigma: a datasheet accuracy is a bound, not a standard deviation.
        def tn(scale: float) -> FloatArray:
            out: FloatArray = np.clip(rng.normal(size=n), -2.0, 2.0) * scale
            return out

        return SensorInstance(
            tau_gain=1.0 + tn(model.tau_gain_instance),
            tau_offset=tn(model.tau_offset_instance),
            q_offset=tn(model.q_offset_instance),
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "tau_gain": self.tau_gain.tolist(),
            "tau_offset": self.tau_offset.tolist(),
            "q_offset": self.q_offset.tolist(),
        }


class SensorState:
    """Applies a `SensorModel` in one session (one seed) of one robot instance.

    The per-session offset is drawn from ``session_rng`` at construction; `measure` draws noise
    and advances the drift from the generator it is given, so a recording seeded on its own is
    reproducible whatever was measured before.
    """

    def __init__(
        self, model: SensorModel, instance: SensorInstance, *, session_rng: np.random.Generator
    ) -> None:
        self.model = model
        self.instance = instance
        n = instance.tau_gain.shape[0]
        self.n = n
        self.session_offset: FloatArray = (
            np.clip(session_rng.normal(size=n), -2.0, 2.0) * model.tau_offset_session
        )

    def initial_drift(self, rng: np.random.Generator) -> FloatArray:
        """A drift value from the process's stationary distribution, (n,) [Nm]."""
        out: FloatArray = np.asarray(
            rng.normal(size=self.n) * self.model.tau_drift, dtype=np.float64
        )
        return out

    def drift_path(self, d0: FloatArray, t: FloatArray, rng: np.random.Generator) -> FloatArray:
        """The drift at times t (T,) [s] starting from d0 at t[0] (exact OU update), (T, n)."""
        m = self.model
        out = np.empty((t.shape[0], self.n))
        if m.tau_drift == 0.0:
            out[:] = 0.0
            return out
        dt = np.diff(t, prepend=t[0])
        a = np.exp(-dt / m.tau_drift_time)
        s = m.tau_drift * np.sqrt(1.0 - a**2)
        w = rng.normal(size=(t.shape[0], self.n))
        d0 = np.asarray(d0, dtype=np.float64)
        span = float(t[-1] - t[0]) / m.tau_drift_time
        if np.allclose(dt[1:], dt[1:2]) and span < 30.0:
            # uniform steps: x_k = a^k (d0 + sum_i<=k a^-i s_i w_i), vectorised
            lam = np.cumsum(np.log(a))  # log a^k (k counted from the first sample)
            inc = np.cumsum(np.exp(-lam)[:, None] * (s[:, None] * w), axis=0)
            out[:] = np.exp(lam)[:, None] * (d0[None, :] + inc)
            return out
        cur = d0.copy()
        for k in range(t.shape[0]):
            cur = a[k] * cur + s[k] * w[k]
            out[k] = cur
        return out

    def measure(
        self,
        q_true: FloatArray,
        tau_true: FloatArray,
        drift: FloatArray,
        rng: np.random.Generator,
    ) -> tuple[FloatArray, FloatArray]:
        """Measured (q, tau) from true values, (T, n) each (or (n,)); drift (same shape) [Nm]."""
        m = self.model
        inst = self.instance
        tau = tau_true * inst.tau_gain + inst.tau_offset + self.session_offset + drift
        if m.tau_noise > 0.0 or m.tau_noise_rel > 0.0:
            sigma = np.sqrt(m.tau_noise**2 + (m.tau_noise_rel * tau_true) ** 2)
            tau = tau + sigma * rng.normal(size=tau_true.shape)
        if m.tau_resolution > 0.0:
            tau = np.round(tau / m.tau_resolution) * m.tau_resolution
        q = q_true + inst.q_offset
        if m.q_noise > 0.0:
            q = q + m.q_noise * rng.normal(size=q_true.shape)
        if m.q_resolution > 0.0:
            q = np.round(q / m.q_resolution) * m.q_resolution
        return np.asarray(q, dtype=np.float64), np.asarray(tau, dtype=np.float64)


def sensor_model_file(path: str | Path) -> SensorModel:
    """A `SensorModel` from a JSON or YAML file holding its fields (see `SensorModel`)."""
    import json

    import yaml

    src = Path(path)
    if src.is_dir():
        raise ConfigError(
            "is a folder, not a sensor model file (JSON/YAML with the model's fields)",
            path=str(src),
            field="--sensor",
        )
    if not src.is_file():
        raise ConfigError(
            f"--sensor {str(path)!r}: not a preset ({', '.join(SENSOR_PRESETS)}) and no such file"
        )
    text = read_text(src, missing="sensor model file not found")
    try:
        doc = json.loads(text) if src.suffix.lower() == ".json" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as e:
        raise ConfigError(
            f"not valid JSON/YAML ({' '.join(str(e).split())})", path=str(src)
        ) from None
    if not isinstance(doc, dict):
        raise ConfigError("expected a mapping of sensor-model fields", path=str(src))
    fields = {f.name: f for f in dataclasses.fields(SensorModel)}
    unknown = sorted(set(doc) - set(fields))
    if unknown:
        raise ConfigError(
            f"unknown field {unknown[0]!r}; valid fields: {', '.join(fields)}", path=str(src)
        )
    required = [n for n, f in fields.items() if f.default is dataclasses.MISSING and n != "name"]
    missing = [n for n in required if n not in doc]
    if missing:
        raise ConfigError(
            f"missing field {missing[0]!r}; a sensor model gives: {', '.join(required)} "
            "(see SensorModel.franka() in docs/sim.md for typical values)",
            path=str(src),
            field=missing[0],
        )
    vals: dict[str, Any] = {"name": str(doc.get("name", src.stem))}
    for k, v in doc.items():
        if k in ("name", "torque_site"):
            continue
        vals[k] = _number(v, src, k)
    if "torque_site" in doc:
        vals["torque_site"] = doc["torque_site"]
    try:
        return SensorModel(**vals)
    except ConfigError as e:
        raise ConfigError(str(e), path=str(src)) from None


def _number(v: Any, src: Path, fld: str) -> float:
    """A number from JSON/YAML (PyYAML reads ``5e-05`` as a string: accepted too)."""
    if isinstance(v, bool):
        raise ConfigError(f"must be a number, got {v!r}", path=str(src), field=fld)
    try:
        return float(v)
    except (TypeError, ValueError):
        raise ConfigError(f"must be a number, got {v!r}", path=str(src), field=fld) from None
