"""`BrowsePanel`: joint sliders that pose the robot, and the marker summary."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from ...robots.markers import MarkerSet
from ._base import Panel, PanelContext, ViewMode
from ._folders import MarkersFolder

if TYPE_CHECKING:
    import viser


class BrowsePanel(Panel):
    """The "browse" mode: one slider per joint (limits of the model, ±π where unlimited) [rad],
    a Home button, and the marker summary."""

    mode: ClassVar[ViewMode] = ViewMode.BROWSE

    def __init__(self, gui: viser.GuiApi, ctx: PanelContext) -> None:
        r = ctx.robot
        with gui.add_folder("Joints", expand_by_default=len(r.joint_names) <= 8):
            self.sliders: list[viser.GuiSliderHandle[float]] = []
            for k, name in enumerate(r.joint_names):
                lo, hi = r.joint_limits[k]
                lo = float(lo) if np.isfinite(lo) else -np.pi
                hi = float(hi) if np.isfinite(hi) else np.pi
                self.sliders.append(
                    gui.add_slider(
                        name,
                        min=lo,
                        max=hi,
                        step=0.01,
                        initial_value=float(np.clip(r.home[k], lo, hi)),
                    )
                )

            def on_slider(_: Any) -> None:
                ctx.update_q(np.array([s.value for s in self.sliders]))

            for s in self.sliders:
                s.on_update(on_slider)
            self.home: viser.GuiButtonHandle = gui.add_button("Home")

            @self.home.on_click
            def _(_: Any) -> None:
                for k, s in enumerate(self.sliders):
                    s.value = float(r.home[k])  # type: ignore[misc]  # viser's setter

        self.markers = MarkersFolder(gui, ctx)

    def widgets(self) -> Mapping[str, Any]:
        return {"sliders": self.sliders, "home": self.home, "markers": self.markers.summary}

    def show_markers(self, markers: MarkerSet) -> None:
        self.markers.show(markers)
