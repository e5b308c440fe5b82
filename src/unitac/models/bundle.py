"""A trained model as a folder: ``config.json`` + ``model.safetensors``; loading never unpickles.

``config.json`` (format ``unitac.bundle``, version 2; `unitac.models.schema` writes and reads
it, and loads version 1 too) holds, declaratively, all a runtime needs:

- ``method``: paper-regression | paper-classification | knn-classifier | knn-regressor |
  model-based | unitac (`unitac.models.methods`, which fits, predicts and gives the live form
  of each); ``method_config``: its typed config (version 2); ``robot``: ``{"name", "profile",
  "model_file", "spec", "mujoco_version"}`` (see `unitac.robots.record`: the robot's profile
  and, for a description file, its compiled MJCF under ``robot/`` so the bundle rebuilds it
  without the original folder; an old bundle's plain robot name still loads), ``joint_names``
  (the input order), ``markers`` (marker-set JSON, or null);
- ``features``: list of ``{"kind": ...}`` (see `unitac.models.features`): the input is their
  concatenation; ``needs``: ``{"tare": bool, "robot_model": bool}``;
- ``normalization``: ``{"kind": "minmax", "range": [-1, 1], "scale": "in_scale", "offset":
  "in_offset"}``: x_n = x * in_scale + in_offset (tensor names);
- ``network`` (MLP methods): ``{"layers": [{"kind": "linear", "weight": ..., "bias": ...},
  {"kind": "relu"}, {"kind": "dropout", "p": 0.3, "inference": "identity"}, ...],
  "heads": {"point": {"weight", "bias", "scale", "offset"}, "contact": {...}, "classes": {...}}}``;
  a linear layer is y = x Wᵀ + b; the point head is p = (h Wᵀ + b) * scale + offset;
- ``output``: how outputs become (p_base, p_contact):
  ``point_zero``: p = point head, contact iff ‖p‖ > ``contact_radius`` (the paper's (0,0,0)
  no-contact trick); ``classes``: softmax over classes (0 = no contact), p = the predicted
  marker's position at the frame's posture (FK of its link point: needs the robot model), contact
  probability = 1 − P(no contact); ``point_contact``: p = point head, contact = sigmoid(logit);
  ``knn_point``/``knn_classes``: the k nearest of ``knn.x`` (normalised features);
  ``model_based``: see `unitac.models.model_based`;
- ``projection``: null or ``{"kind": "surface"}``: snap p to the nearest of the sampled surface
  points ``surface.link_index`` (into ``surface_links``) / ``surface.p_link`` at the frame's q;
- ``training``: how it was trained (method options, seed, data, frames, time).

Tensors are float32 for network weights, float64 for the rest; integer index arrays are int64.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import BundleError, joint_mismatch
from ..robots.markers import MarkerSet
from ..types import FloatArray
from .detector import Detector
from .features import compute_features, leg_wrench_batch, needs_legs, needs_tare, parse_features
from .methods import get_method
from .methods.base import MethodConfig
from .methods.base import Prediction as Prediction
from .schema import BUNDLE_FORMAT as BUNDLE_FORMAT
from .schema import BUNDLE_VERSION as BUNDLE_VERSION
from .schema import METHODS as METHODS
from .schema import check_tensors, method_config, read_config

if TYPE_CHECKING:
    from ..robots.model import RobotModel
    from .mlp import UniTacNet

CONFIG_FILE = "config.json"
WEIGHTS_FILE = "model.safetensors"


@dataclass
class Bundle:
    """A trained model: declarative `config` + named `tensors` (see the module docstring)."""

    config: dict[str, Any]
    tensors: dict[str, NDArray[Any]]
    _robot: RobotModel | None = field(default=None, repr=False)
    _cache: dict[str, Any] = field(default_factory=dict, repr=False)
    _path: Path | None = field(default=None, repr=False)

    # -- properties -----------------------------------------------------------------------
    @property
    def method(self) -> str:
        return str(self.config["method"])

    @property
    def method_config(self) -> MethodConfig:
        """The method's typed config (``method_config``; a version-1 bundle's is read from its
        ``training.options`` on load)."""
        return method_config(self.config, source=str(self._path or "bundle config"))

    @property
    def robot_name(self) -> str:
        entry = self.config["robot"]
        return str(entry.get("name", "") if isinstance(entry, dict) else entry)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(self.config["joint_names"])

    @property
    def features(self) -> list[dict[str, str]]:
        return parse_features(self.config["features"])

    @property
    def needs_tare(self) -> bool:
        return bool(self.config.get("needs", {}).get("tare", False))

    @property
    def markers(self) -> MarkerSet | None:
        doc = self.config.get("markers")
        return None if doc is None else MarkerSet.from_json(doc, source="bundle config markers")

    def attach_robot(self, robot: RobotModel) -> None:
        """Use this robot model (FK, gravity, projection) instead of loading it by name."""
        if tuple(robot.joint_names) != self.joint_names:
            raise BundleError(
                f"robot {robot.name!r}'s joints do not match the bundle's "
                f"({joint_mismatch(robot.joint_names, self.joint_names)})"
            )
        self._robot = robot
        self._cache.clear()

    def robot_model(self) -> RobotModel:
        if self._robot is None:
            from ..robots.record import robot_from_entry

            robot = robot_from_entry(self.config["robot"], self._path or Path("."))
            self.attach_robot(robot)
            return robot
        return self._robot

    def tensor(self, name: str) -> NDArray[Any]:
        if name not in self.tensors:
            raise BundleError(
                f"tensor {name!r} missing from {WEIGHTS_FILE}; has: {sorted(self.tensors)}"
            )
        return self.tensors[name]

    # -- save / load ------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the folder atomically (a temporary folder renamed into place).

        Refused (`OutputFolderError`) unless `path` is absent, empty or an earlier bundle
        holding only what this tool wrote (`unitac.data.outputs.replace_output_dir`); a write
        that fails (full disk, read-only folder) raises `BundleError` naming the path and
        leaves the earlier bundle as it was.
        """
        from safetensors.numpy import save_file

        from ..data.outputs import replace_output_dir

        path = Path(path)

        def fill(tmp: Path) -> None:
            if self._robot is not None and isinstance(self.config.get("robot"), dict):
                from ..robots.record import embed_robot

                self.config["robot"] = embed_robot(self._robot, tmp)
            try:
                save_file(
                    {k: np.ascontiguousarray(v) for k, v in self.tensors.items()},
                    str(tmp / WEIGHTS_FILE),
                )
            except OSError:
                raise
            except Exception as e:  # safetensors raises its own error type (full disk...)
                raise BundleError(f"{path}: cannot write {WEIGHTS_FILE} ({e})") from None
            (tmp / CONFIG_FILE).write_text(json.dumps(self.config, indent=1, default=_json_default))

        return replace_output_dir(path, kind="bundle", fill=fill)

    @staticmethod
    def load(path: str | Path) -> Bundle:
        from safetensors.numpy import load_file

        path = Path(path)
        cfg_path, w_path = path / CONFIG_FILE, path / WEIGHTS_FILE
        if not path.is_dir():
            raise BundleError(
                f"{path}: not a bundle folder (expected {CONFIG_FILE} and {WEIGHTS_FILE})"
            )
        for p in (cfg_path, w_path):
            if not p.is_file():
                raise BundleError(
                    f"{p}: missing; a bundle folder holds {CONFIG_FILE} and {WEIGHTS_FILE}"
                )
        try:
            config = json.loads(cfg_path.read_text())
        except json.JSONDecodeError as e:
            raise BundleError(f"{cfg_path}: not valid JSON (line {e.lineno}: {e.msg})") from None
        except (OSError, UnicodeDecodeError) as e:
            raise BundleError(f"{cfg_path}: cannot read ({e})") from None
        config = read_config(config, source=str(cfg_path))
        try:
            tensors = dict(load_file(str(w_path)))
        except Exception as e:  # safetensors raises its own error types
            raise BundleError(f"{w_path}: cannot read safetensors ({e})") from None
        check_tensors(config, tensors, source=str(w_path))
        return Bundle(config, tensors, _path=path)

    # -- inference ------------------------------------------------------------------------
    def input_features(
        self,
        q: FloatArray,
        tau: FloatArray,
        *,
        tare: FloatArray | None = None,
        q_rest: FloatArray | None = None,
    ) -> FloatArray:
        """Raw (unnormalised) features (N, d) of frames q, tau (N, n); q_rest: the tare's
        posture (n,) or (N, n) [rad], for the ``leg_wrench`` feature."""
        specs = self.features
        robot = self.robot_model() if any(s["kind"] == "tau_minus_gravity" for s in specs) else None
        if needs_legs(specs):
            if tare is None or q_rest is None:
                raise BundleError(
                    "this bundle's 'leg_wrench' feature needs tare= (rest torques [Nm]) and "
                    "q_rest= (the tare's posture [rad])"
                )
            lw = leg_wrench_batch(self.robot_model(), q, tau, np.asarray(tare), q_rest)
            return compute_features(specs, q, tau, tare=tare, robot=robot, leg_wrench=lw)
        if needs_tare(specs) and tare is None:
            raise BundleError(
                f"bundle method {self.method!r} uses features {[s['kind'] for s in specs]}: pass "
                "tare= "
                "(the rest torques of the posture, (n,) [Nm])"
            )
        return compute_features(specs, q, tau, tare=tare, robot=robot)

    def forward_numpy(
        self,
        q: FloatArray,
        tau: FloatArray,
        *,
        tare: FloatArray | None = None,
        t: FloatArray | None = None,
        episode: NDArray[Any] | None = None,
    ) -> tuple[FloatArray, FloatArray]:
        """Pure-numpy reference inference: p_base (N, 3) [m], p_contact (N,) in [0, 1].

        q, tau: (N, n) or (n,) in `joint_names` order [rad], [Nm]; tare: rest torques (n,) or
        (N, n) [Nm] for bundles whose features need it; t, episode: see `predict`.
        """
        pred = self.predict(q, tau, tare=tare, t=t, episode=episode)
        return pred.p_base, pred.p_contact

    def predict(
        self,
        q: FloatArray,
        tau: FloatArray,
        *,
        tare: FloatArray | None = None,
        t: FloatArray | None = None,
        episode: NDArray[Any] | None = None,
        q_rest: FloatArray | None = None,
    ) -> Prediction:
        """Outputs for frames q, tau (N, n). tare: rest torques (n,) or (N, n) [Nm]; t: (N,)
        times [s] and episode: (N,) recording ids, for bundles on the press torque (``press``
        in the config): the frames must then be in time order per recording, and are run
        causally as a live stream would (`unitac.runtime.press`); q_rest: the tare's posture
        (n,) or (N, n) [rad] for bundles with the ``leg_wrench`` feature.

        The method (`unitac.models.methods`) gives the point (and class, force); the contact
        detector, where the bundle has one, the contact probability; then the projection."""
        q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        tau = np.atleast_2d(np.asarray(tau, dtype=np.float64))
        n = len(self.joint_names)
        if q.shape[1] != n or tau.shape != q.shape:
            raise BundleError(
                f"q {q.shape} and tau {tau.shape} must be (N, {n}) for joints "
                f"{list(self.joint_names)}"
            )
        det = Detector.from_config(self.config, self.tensors)
        z_press: FloatArray | None = None
        tau_in = tau
        if self.config.get("press") and det is not None:
            tau_in, z_press = self._press(det, tau, tare, t, episode)
        pred = get_method(self.method).predict(self, q, tau_in, tare=tare, q_rest=q_rest)
        if det is not None:
            if tare is None:
                raise BundleError(
                    "this bundle's contact detector needs tare= (rest torques, (n,) [Nm])"
                )
            z = z_press if z_press is not None else det.score(tau, np.asarray(tare, np.float64))
            pred = Prediction(pred.p_base, det.probability_of_score(z), pred.cls, pred.force)
        if self.config.get("refine") is not None:  # the robot model refines contact frames
            from .refine import refine_prediction

            pred = refine_prediction(self, q, tau_in, pred, tare=tare, q_rest=q_rest, tau_frame=tau)
        if self.config.get("projection"):
            p, _ = self._projector().project(q, pred.p_base)
            pred = Prediction(p, pred.p_contact, pred.cls, pred.force)
        return pred

    def _press(
        self,
        det: Detector,
        tau: FloatArray,
        tare: FloatArray | None,
        t: FloatArray | None,
        episode: NDArray[Any] | None,
    ) -> tuple[FloatArray, FloatArray]:
        """Press torques (N, n) [Nm] and smoothed detector scores (N,) (`unitac.runtime.press`)."""
        from ..runtime.press import PressSpec, press_batch

        if tare is None or t is None:
            raise BundleError(
                "this bundle estimates from the press so far: pass tare= (rest torques [Nm]) and "
                "t= (frame times [s], with episode= the recording of each frame)"
            )
        return press_batch(
            tau,
            tare,
            t,
            sigma=det.sigma,
            threshold=det.threshold,
            spec=PressSpec.from_json(self.config["press"]),
            episode=episode,
            proj=det.proj,
        )

    def class_points(self, q: FloatArray, cls: NDArray[np.int64]) -> FloatArray:
        """Position of each predicted class at the frame's posture, (N, 3) [m]; (0, 0, 0) for
        class 0 (no contact). FK of the marker's link point when the config says ``fk``."""
        table = self.tensor("classes.positions").astype(np.float64)
        p: FloatArray = table[cls].copy()
        if self.config.get("classes", {}).get("points") != "fk":
            return p
        markers = self.markers
        if markers is None:
            return p
        robot = self.robot_model()
        ids = self.config["classes"]["marker_ids"]
        for c in np.unique(cls):
            if c == 0:
                continue
            mk = markers.by_id(int(ids[int(c) - 1]))
            rows = np.nonzero(cls == c)[0]
            rot, org = _link_poses(robot, mk.link, q[rows])
            p[rows] = np.einsum("bij,j->bi", rot, mk.point.p_link) + org
        return p

    def _surface(self) -> Any:
        from .model_based import CandidateSet

        return CandidateSet(
            tuple(self.config["surface_links"]),
            self.tensor("surface.link_index").astype(np.int64),
            self.tensor("surface.p_link").astype(np.float64),
            self.tensor("surface.n_link").astype(np.float64),
        )

    def _projector(self) -> Any:
        from .projection import SurfaceProjector

        proj = self._cache.get("projector")
        if proj is None:
            proj = SurfaceProjector(self.robot_model(), self._surface())
            self._cache["projector"] = proj
        return proj

    # -- torch ------------------------------------------------------------------------------
    def torch_module(self) -> UniTacNet:
        """The MLP as a torch module in eval mode (MLP methods only)."""
        import torch

        from .mlp import UniTacNet

        if "network" not in self.config:
            raise BundleError(
                f"method {self.method!r} has no network; MLP methods: paper-regression, "
                "paper-classification, unitac"
            )
        net_cfg = self.config["network"]
        heads = list(net_cfg["heads"])
        n_classes = int(self.tensor("heads.classes.weight").shape[0]) if "classes" in heads else 0
        net = UniTacNet(
            int(net_cfg["in_dim"]),
            heads=heads,
            n_classes=n_classes,
            hidden=net_cfg["hidden"],
            dropout=float(net_cfg["dropout"]),
        )
        state = {
            k: torch.from_numpy(np.array(self.tensors[k], dtype=np.float32))
            for k in net.state_dict()
        }
        net.load_state_dict(state)
        net.eval()
        return net


def _link_poses(robot: RobotModel, link: str, q: FloatArray) -> tuple[FloatArray, FloatArray]:
    rot, org = robot.link_poses((link,), np.atleast_2d(q))
    return rot[:, 0], org[:, 0]


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
