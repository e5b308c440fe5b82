"""ONNX export of a bundle's network (MLP methods).

The ONNX graph maps raw features ``features`` (N, d) float32 — the bundle's feature list,
concatenated, as `Bundle.input_features` computes them — to its heads, in this order:
``point`` (N, 3) [m, robot base frame], ``contact`` (N,) logit, ``classes`` (N, C) logits (only
the heads the bundle has). Normalisation is inside the graph; post-processing (contact radius,
class → marker position, surface projection) is not: read it from ``config.json``.
"""

from __future__ import annotations

import warnings
from pathlib import Path

from ..data.outputs import replace_output_file
from ..errors import BundleError, ConfigError, DependencyError
from .bundle import Bundle

#: ONNX metadata entry that marks a file as written by `export_onnx` (safe to replace)
ONNX_MARKER_KEY = "unitac.format"
ONNX_MARKER_VALUE = "unitac.onnx"


OPSET_MIN = 9
"""Lowest ONNX opset written: below 9 the exporter makes the weights graph inputs (ONNX IR v3)."""


def opset_range() -> tuple[int, int]:
    """The opsets `export_onnx` writes: `OPSET_MIN` to the highest the installed torch's
    TorchScript exporter supports (17, torch's default, where torch does not say)."""
    try:
        from torch.onnx import _constants

        hi = int(_constants.ONNX_TORCHSCRIPT_EXPORTER_MAX_OPSET)
    except (ImportError, AttributeError):
        hi = 17
    return OPSET_MIN, max(hi, OPSET_MIN)


def export_onnx(bundle: Bundle, path: str | Path, *, opset: int = 17) -> Path:
    """Write the bundle's network as ONNX to `path`; returns the path. `ConfigError` for an
    opset outside `opset_range`."""
    import torch

    lo, hi = opset_range()
    if isinstance(opset, bool) or not isinstance(opset, int) or not lo <= opset <= hi:
        raise ConfigError(f"must be an integer in {lo}..{hi}, got {opset!r}", field="opset")

    if "network" not in bundle.config:
        raise BundleError(
            f"method {bundle.method!r} has no network to export; "
            "ONNX export works for paper-regression, paper-classification, unitac"
        )
    try:
        import onnx
    except ImportError:
        raise DependencyError("onnx", "train") from None
    net = bundle.torch_module()
    heads = list(net.head_names)

    class _Tuple(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.net = net

        def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
            out = self.net(x)
            return tuple(out[h] for h in heads)

    x = torch.zeros(2, int(bundle.config["network"]["in_dim"]))

    def write(tmp: Path) -> None:
        with warnings.catch_warnings():
            # the TorchScript exporter is deprecated, but the new one needs onnxscript (not a dep)
            warnings.simplefilter("ignore", DeprecationWarning)
            torch.onnx.export(
                _Tuple().eval(),
                (x,),
                str(tmp),
                input_names=["features"],
                output_names=heads,
                dynamic_axes={"features": {0: "N"}, **{h: {0: "N"} for h in heads}},
                opset_version=opset,
                dynamo=False,
            )
        model = onnx.load(str(tmp))
        entry = model.metadata_props.add()
        entry.key, entry.value = ONNX_MARKER_KEY, ONNX_MARKER_VALUE  # our format marker
        onnx.checker.check_model(model)
        onnx.save(model, str(tmp))

    return replace_output_file(path, kind="an ONNX export", is_ours=_is_our_onnx, write=write)


def _is_our_onnx(path: Path) -> bool:
    """Whether `path` is an ONNX file this tool exported (its metadata carries our marker)."""
    import onnx

    try:
        model = onnx.load(str(path), load_external_data=False)
    except Exception:  # not ONNX at all (onnx raises DecodeError and others)
        return False
    return any(
        p.key == ONNX_MARKER_KEY and p.value == ONNX_MARKER_VALUE for p in model.metadata_props
    )
