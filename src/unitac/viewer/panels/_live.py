"""`LivePanel`: the live contact estimate, the recent touch events and the torque traces."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from ...types import ContactEstimate, FloatArray, TouchEvent
from ._base import Panel, PanelContext, ViewMode
from ._folders import TorqueFolder

if TYPE_CHECKING:
    import viser


class LivePanel(Panel):
    """The "live" mode: where the touch is (probability, region, link, point [m] base frame,
    force), the recent touch events, and the joint torques (open). The viewer highlights the
    touched region on the robot."""

    mode: ClassVar[ViewMode] = ViewMode.LIVE
    highlights_regions: ClassVar[bool] = True
    shows_events: ClassVar[bool] = True
    shows_torque: ClassVar[bool] = True

    def __init__(self, gui: viser.GuiApi, ctx: PanelContext) -> None:
        with gui.add_folder("Contact"):
            self.estimate: viser.GuiMarkdownHandle = gui.add_markdown("no estimate yet")
            self.events: viser.GuiMarkdownHandle = gui.add_markdown("*no touches yet*")
        self.torque = TorqueFolder(gui, ctx, expand=True)

    def widgets(self) -> Mapping[str, Any]:
        return {"estimate": self.estimate, "events": self.events, "torque": self.torque.plot}

    def show_estimate(
        self, estimate: ContactEstimate | None, *, force: FloatArray | None, force_label: str
    ) -> None:
        if estimate is None:
            self.estimate.content = "no estimate"
            return
        est = estimate
        p = float(np.clip(est.in_contact, 0.0, 1.0))
        x, y, z = (float(v) for v in est.p_contact)
        region = est.region or "?"
        state = "**in contact**" if p >= 0.5 else "no contact"
        f_txt = ""
        if force is not None and np.all(np.isfinite(force)):
            f_txt = f"  \n{force_label} {float(np.linalg.norm(force)):.1f} N (arrow)"
        conf = ""
        if est.region_probs:
            probs = est.region_probs
            best = max(probs, key=lambda k: probs[k])
            conf = f"  \nmost likely **{best}** (p {probs[best]:.2f})"
        self.estimate.content = (
            f"{state} · p = {p:.2f}  \nregion **{region}** · link `{est.link or '?'}`  \n"
            f"p = ({x:+.3f}, {y:+.3f}, {z:+.3f}) m{f_txt}{conf}"
        )

    def show_events(self, events: Sequence[TouchEvent]) -> None:
        lines = [f"- {ev.t:.2f} s · **{ev.kind}** · {ev.region or ''}" for ev in reversed(events)]
        self.events.content = "Recent touches  \n" + "\n".join(lines)

    def show_torque(self, t: FloatArray, dtau: FloatArray) -> None:
        self.torque.show(t, dtau)
