"""Plain values passed between the stages (see DESIGN.md, "Core values").

Conventions: SI units; names carry the frame (``p_base`` is in the robot base frame: FR3 base
link, Spot body frame x forward / y left / z up). Joint vectors are in the robot's declared order.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class JointFrame:
    """One sample of proprioception.

    t: time [s]; q: joint positions, (n,) [rad]; tau: measured joint torques, (n,) [Nm]
    (libfranka ``tau_J`` / Spot ``load`` sign convention).
    """

    t: float
    q: FloatArray
    tau: FloatArray


@dataclass(frozen=True, slots=True)
class GroundTruth:
    """What the simulator knows about a frame: the applied contact, if any.

    p_base: contact point in the robot base frame [m] (None: no contact);
    f_base: force applied *on* the robot, in the base frame [N]; link: the touched link.
    """

    p_base: FloatArray | None = None
    f_base: FloatArray | None = None
    link: str | None = None
    marker_id: int | None = None

    @property
    def in_contact(self) -> bool:
        return self.p_base is not None


@dataclass(frozen=True, slots=True)
class SurfacePoint:
    """A point on a link's surface.

    p_link: position in the link frame, (3,) [m]; normal_link: outward unit normal in the link
    frame, (3,); region: body-region label (front, rear, left, right, top, arm, gripper, or a
    link name).
    """

    link: str
    p_link: FloatArray
    normal_link: FloatArray
    region: str


@dataclass(frozen=True, slots=True)
class Marker:
    """A numbered surface point that the toucher is asked to touch."""

    id: int
    point: SurfacePoint

    @property
    def link(self) -> str:
        return self.point.link

    @property
    def region(self) -> str:
        return self.point.region


@dataclass(frozen=True, slots=True)
class ContactEstimate:
    """What the touch sensor says about one frame.

    p_contact: estimated contact point in the robot base frame, (3,) [m];
    in_contact: contact probability in [0, 1]; force: estimated force applied on the robot at
    the contact, robot base frame, (3,) [N] (None when the sensor has no force estimate;
    meaningful while in contact);
    region_probs: calibrated probability of each region of a region map (sums to <= 1, the
    rest is "no region / unsure"); None where not computed (it is computed only while a touch
    is being decided, off the per-frame path);
    p_decision: the point the decisions read (region confidence, touch events, dispatcher),
    (3,) [m] base frame, where it is not p_contact: a refining bundle that reports its
    posterior's mean (``refine.report``) decides on its mode, the point its region confidence
    was calibrated on; None: p_contact. link and region are the decision point's.
    """

    t: float
    p_contact: FloatArray
    in_contact: float
    link: str | None = None
    region: str | None = None
    force: FloatArray | None = None
    region_probs: Mapping[str, float] | None = None
    p_decision: FloatArray | None = None

    @property
    def decision_point(self) -> FloatArray:
        """The point (3,) [m] the decisions read: p_decision, or p_contact where None."""
        return self.p_contact if self.p_decision is None else self.p_decision


#: ``clock``: the source's timestamps jumped (see `unitac.runtime.loop`)
TouchEventKind = Literal["start", "move", "end", "stale", "clock"]


@dataclass(frozen=True, slots=True)
class TouchEvent:
    """A touch starting, moving to another region, ending, the stream going stale, or its
    clock jumping (``clock``).

    force: estimated force on the robot at the contact when the event fired, base frame, (3,)
    [N] (None: not estimated); confidence: the probability of the most probable region of the
    region map when the event fired (None: not computed).
    """

    kind: TouchEventKind
    t: float
    region: str | None = None
    point: FloatArray | None = field(default=None)
    force: FloatArray | None = None
    confidence: float | None = None


@dataclass(frozen=True)
class EpisodeArrays:
    """One recording as arrays (what a source records and a dataset episode stores).

    t: (T,) [s], strictly increasing; q: (T, n) [rad]; tau: (T, n) [Nm];
    contact: (T,) bool, True where a touch is applied; p_base: (T, 3) contact point in the robot
    base frame [m], NaN where no contact; f_base: (T, 3) force on the robot, base frame [N], NaN
    where unknown (real robots) or no contact; link: touched link (None for no-contact).
    extra: further per-frame columns, name -> (T, k) array (e.g. Franka tau_ext_hat_filtered).
    """

    t: FloatArray
    q: FloatArray
    tau: FloatArray
    contact: NDArray[np.bool_]
    p_base: FloatArray
    f_base: FloatArray
    link: str | None = None
    extra: dict[str, FloatArray] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.t.shape[0])
