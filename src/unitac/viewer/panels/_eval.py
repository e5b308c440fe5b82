"""`EvalPanel`: an evaluation report's accuracy-vs-ε curves, per-region error, heat legend and
the marker summary."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from ...robots.markers import MarkerSet
from ...types import FloatArray
from ..eval_view import EvalView
from ._base import JOINT_PALETTE, Panel, PanelContext, ViewMode
from ._folders import MarkersFolder

if TYPE_CHECKING:
    import viser


class EvalPanel(Panel):
    """The "eval" mode: accuracy [%] vs ε [cm] per method, a table of the mean error per region
    [cm], the legend of the error heat on the markers, and the marker summary."""

    mode: ClassVar[ViewMode] = ViewMode.EVAL

    def __init__(self, gui: viser.GuiApi, ctx: PanelContext) -> None:
        import viser.uplot as up

        with gui.add_folder("Evaluation"):
            self.title: viser.GuiMarkdownHandle = gui.add_markdown("no report loaded")
            self.plot: viser.GuiUplotHandle = gui.add_uplot(
                data=(np.array([0.0, 1.0]), np.zeros(2)),
                series=(
                    up.Series(label="ε [cm]"),
                    up.Series(label="accuracy", stroke="#1f77b4", width=2),
                ),
                scales={"x": up.Scale(time=False), "y": up.Scale(range=(0.0, 100.0))},
                aspect=1.4,
            )
            self.regions: viser.GuiMarkdownHandle = gui.add_markdown(" ")
            self.legend: viser.GuiMarkdownHandle = gui.add_markdown(" ")
        self.markers = MarkersFolder(gui, ctx)

    def widgets(self) -> Mapping[str, Any]:
        return {
            "eval_title": self.title,
            "eval_plot": self.plot,
            "eval_regions": self.regions,
            "eval_legend": self.legend,
            "markers": self.markers.summary,
        }

    def show_eval(self, view: EvalView) -> None:
        import viser.uplot as up

        series: list[up.Series] = [up.Series(label="ε [cm]")]
        data: list[FloatArray] = [np.asarray(view.eps_m) * 100.0]
        for k, (label, acc) in enumerate(view.curves.items()):
            stroke = JOINT_PALETTE[k % len(JOINT_PALETTE)]
            series.append(up.Series(label=label, stroke=stroke, width=2))
            data.append(np.asarray(acc) * 100.0)
        self.plot.series = tuple(series)
        self.plot.data = tuple(data)
        self.title.content = f"**{view.title or 'accuracy vs ε'}**  \naccuracy [%] vs ε [cm]"
        if view.region_error_m:
            rows = "\n".join(
                f"| {reg} | {err * 100:.1f} |" for reg, err in sorted(view.region_error_m.items())
            )
            self.regions.content = "| region | error [cm] |\n|---|---|\n" + rows

    def show_heat_legend(self, view: EvalView, *, vmin_m: float, vmax_m: float) -> None:
        own = "its own" if view.marker_error_m else "its region's"
        self.legend.content = (
            f"marker colour = {own} mean error: blue {vmin_m * 100:.1f} cm → "
            f"red {vmax_m * 100:.1f} cm"
        )

    def show_markers(self, markers: MarkerSet) -> None:
        self.markers.show(markers)
