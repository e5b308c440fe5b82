"""`Panel`: the side panel of one view mode (its widgets and how it shows the viewer's values).

The viewer draws the scene (robot, markers, target pin, estimate, force arrow) for every mode;
the panel holds the mode's GUI widgets as typed attributes and turns the values the viewer hands
it into text and plot data. A hook a mode does not show is a no-op.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING, Any, ClassVar

from ...robots.markers import MarkerSet
from ...robots.model import RobotModel
from ...types import ContactEstimate, FloatArray, TouchEvent
from ..eval_view import EvalView

if TYPE_CHECKING:
    import viser

    from ..viewer import TargetState


class ViewMode(StrEnum):
    """What the viewer shows beside the robot: joint sliders (browse), the collection target and
    controls (collect), the live estimate and torques (live), or an evaluation report (eval).
    A member is its name as text (``ViewMode.LIVE == "live"``)."""

    BROWSE = "browse"
    COLLECT = "collect"
    LIVE = "live"
    EVAL = "eval"


#: the view modes by name, in the order the CLI lists them
VIEW_MODES: tuple[str, ...] = tuple(m.value for m in ViewMode)

#: line colours of the joints' torque traces and of the evaluation curves
JOINT_PALETTE = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
    "#393b79",
    "#637939",
    "#8c6d31",
    "#843c39",
    "#7b4173",
    "#3182bd",
    "#e6550d",
    "#31a354",
    "#756bb1",
    "#636363",
)


@dataclass(frozen=True)
class PanelContext:
    """What a panel's widgets may reach in the viewer: the robot, and the viewer's actions.

    update_q: draw the robot at joint positions (n,) [rad]; press: emit an operator command;
    rezero_torque: take the current torques as the traces' zero; show_marker_ids: show or hide
    the marker id labels.
    """

    robot: RobotModel
    update_q: Callable[[FloatArray], None]
    press: Callable[[str], None]
    rezero_torque: Callable[[], None]
    show_marker_ids: Callable[[bool], None]


class Panel(ABC):
    """The GUI of one view mode, built into the viser GUI when constructed.

    mode: the mode it shows; highlights_regions: the viewer samples the surface for the
    touched-region highlight; shows_events / shows_torque: it lists touch events / plots the
    joint torques (the viewer skips that work otherwise).
    """

    mode: ClassVar[ViewMode]
    highlights_regions: ClassVar[bool] = False
    shows_events: ClassVar[bool] = False
    shows_torque: ClassVar[bool] = False

    @abstractmethod
    def __init__(self, gui: viser.GuiApi, ctx: PanelContext) -> None:
        """Add the mode's widgets to `gui` (after the viewer's title line)."""

    @abstractmethod
    def widgets(self) -> Mapping[str, Any]:
        """The panel's value widgets by name ("target", "estimate", "torque", ...), for scripts
        and tests that read what the panel shows."""

    def show_markers(self, markers: MarkerSet) -> None:
        """A new marker set is drawn."""
        return None

    def show_target(self, state: TargetState) -> None:
        """The collection target changed."""
        return None

    def show_estimate(
        self, estimate: ContactEstimate | None, *, force: FloatArray | None, force_label: str
    ) -> None:
        """A new contact estimate (None: none); force: the force drawn as an arrow (3,) [N]
        base frame, None when none is; force_label: what the arrow's force is called."""
        return None

    def show_events(self, events: Sequence[TouchEvent]) -> None:
        """The most recent touch events, oldest first."""
        return None

    def show_torque(self, t: FloatArray, dtau: FloatArray) -> None:
        """Torque traces: times (T,) [s] and normalised Δτ (n, T), one row per joint."""
        return None

    def show_eval(self, view: EvalView) -> None:
        """Evaluation results (accuracy curves, per-region error)."""
        return None

    def show_heat_legend(self, view: EvalView, *, vmin_m: float, vmax_m: float) -> None:
        """The marker error heat is drawn from vmin_m (blue) to vmax_m (red) [m]."""
        return None
