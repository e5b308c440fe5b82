"""Widget groups that several panels share: the marker summary and the torque traces."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ...robots.markers import MarkerSet
from ...types import FloatArray
from ._base import JOINT_PALETTE, PanelContext

if TYPE_CHECKING:
    import viser


class MarkersFolder:
    """A collapsed "Markers" folder: how many markers per region, and an id-label switch."""

    def __init__(self, gui: viser.GuiApi, ctx: PanelContext) -> None:
        with gui.add_folder("Markers", expand_by_default=False):
            self.summary: viser.GuiMarkdownHandle = gui.add_markdown("no markers")
            self.show_ids: viser.GuiCheckboxHandle = gui.add_checkbox(
                "Show marker ids", initial_value=True
            )

        @self.show_ids.on_update
        def _(_: Any) -> None:
            ctx.show_marker_ids(self.show_ids.value)

    def show(self, markers: MarkerSet) -> None:
        counts = ", ".join(f"{reg} {n}" for reg, n in sorted(markers.region_counts().items()))
        self.summary.content = f"{len(markers)} markers ({markers.layout}): {counts}"


class TorqueFolder:
    """A "Joint torques" folder: Δτ from no contact of every joint, normalised, and a button
    that takes the current torques as the new zero."""

    def __init__(self, gui: viser.GuiApi, ctx: PanelContext, *, expand: bool) -> None:
        import viser.uplot as up

        names = ctx.robot.joint_names
        with gui.add_folder("Joint torques", expand_by_default=expand):
            gui.add_markdown("Δτ from no contact, normalised per joint")
            series: list[up.Series] = [up.Series(label="t [s]")]
            series += [
                up.Series(label=name, stroke=JOINT_PALETTE[k % len(JOINT_PALETTE)], width=1.5)
                for k, name in enumerate(names)
            ]
            empty = (np.zeros(2), *[np.zeros(2) for _ in names])
            self.plot: viser.GuiUplotHandle = gui.add_uplot(
                data=empty,
                series=tuple(series),
                scales={"x": up.Scale(time=False), "y": up.Scale(range=(-1.05, 1.05))},
                legend=up.Legend(show=False),
                aspect=1.6,
            )
            self.zero: viser.GuiButtonHandle = gui.add_button("Zero torques")

        @self.zero.on_click
        def _(_: Any) -> None:
            ctx.rezero_torque()

    def show(self, t: FloatArray, dtau: FloatArray) -> None:
        self.plot.data = (t, *dtau)
