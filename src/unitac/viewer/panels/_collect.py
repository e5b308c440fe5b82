"""`CollectPanel`: the collection target and prompt, the operator's buttons, the torque traces
and the marker summary."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar

from ...robots.markers import MarkerSet
from ...types import FloatArray
from ._base import Panel, PanelContext, ViewMode
from ._folders import MarkersFolder, TorqueFolder

if TYPE_CHECKING:
    import viser

    from ..viewer import TargetState

#: operator commands the collection controls emit
OPERATOR_COMMANDS: tuple[str, ...] = ("record", "next", "redo", "quit")


class CollectPanel(Panel):
    """The "collect" mode: what to touch now, a prompt line, one button per operator command
    (`OPERATOR_COMMANDS`), the joint torques (collapsed) and the marker summary."""

    mode: ClassVar[ViewMode] = ViewMode.COLLECT
    shows_torque: ClassVar[bool] = True

    def __init__(self, gui: viser.GuiApi, ctx: PanelContext) -> None:
        with gui.add_folder("Collection"):
            self.target: viser.GuiMarkdownHandle = gui.add_markdown("waiting for the protocol…")
            self.prompt: viser.GuiMarkdownHandle = gui.add_markdown(" ")
            self.buttons: dict[str, viser.GuiButtonHandle] = {}
            for cmd in OPERATOR_COMMANDS:
                btn = gui.add_button(cmd.capitalize())

                def handler(_: Any, cmd: str = cmd) -> None:
                    ctx.press(cmd)

                btn.on_click(handler)
                self.buttons[cmd] = btn
        self.torque = TorqueFolder(gui, ctx, expand=False)
        self.markers = MarkersFolder(gui, ctx)

    def widgets(self) -> Mapping[str, Any]:
        return {
            "target": self.target,
            "prompt": self.prompt,
            "torque": self.torque.plot,
            "markers": self.markers.summary,
        }

    def show_target(self, state: TargetState) -> None:
        sp = state.point
        where = ""
        if state.index is not None and state.total:
            where = f" ({state.index + 1} of {state.total})"
        if sp is None:
            self.target.content = (
                f"**Hands off the robot**{where}" if state.label or where else "no target"
            )
        else:
            self.target.content = (
                f"**Touch {state.label}**{where}  \nregion **{sp.region}** · link `{sp.link}`"
            )
        self.prompt.content = state.prompt or " "

    def show_torque(self, t: FloatArray, dtau: FloatArray) -> None:
        self.torque.show(t, dtau)

    def show_markers(self, markers: MarkerSet) -> None:
        self.markers.show(markers)
