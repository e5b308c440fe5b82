"""The viewer's panels: one class per view mode, chosen from `ViewMode`, its widgets typed
attributes that the viewer's values reach (no browser; test_browser.py looks at the page)."""

from __future__ import annotations

import numpy as np
import pytest

from public_api import check_public_api
from unitac.errors import ConfigError
from unitac.robots.markers import MarkerSet
from unitac.robots.model import RobotModel
from unitac.types import ContactEstimate, TouchEvent
from unitac.viewer import OPERATOR_COMMANDS, VIEW_MODES, Viewer
from unitac.viewer import panels as P

PANELS_PUBLIC = {
    "BrowsePanel", "CollectPanel", "EvalPanel", "JOINT_PALETTE", "LivePanel", "MarkersFolder",
    "OPERATOR_COMMANDS", "PANELS", "Panel", "PanelContext", "TorqueFolder", "VIEW_MODES",
    "ViewMode", "view_mode",
}  # fmt: skip


def test_panels_public_api_is_the_documented_list() -> None:
    check_public_api(P, PANELS_PUBLIC)


def test_every_mode_has_its_own_panel_class() -> None:
    assert set(P.PANELS) == set(VIEW_MODES) == {"browse", "collect", "live", "eval"}
    assert len(set(P.PANELS.values())) == len(VIEW_MODES)
    for mode, cls in P.PANELS.items():
        assert issubclass(cls, P.Panel) and cls.mode == mode


def test_view_mode_names_the_valid_modes() -> None:
    assert P.view_mode("eval") == "eval"
    with pytest.raises(ConfigError, match=r"'Live' is not valid; choose one of browse, collect"):
        P.view_mode("Live")


@pytest.mark.parametrize("mode", VIEW_MODES)
def test_the_viewer_builds_the_panel_of_its_mode(
    mode: str, arm: RobotModel, arm_markers: MarkerSet
) -> None:
    with Viewer(arm, markers=arm_markers, mode=mode, port=0, start=False) as v:
        assert type(v.panel) is P.PANELS[v.mode]
        # only the live panel asks for the touched-region samples
        v.wait_until_drawn(frames=1)
        widgets = v.panel.widgets()
        assert ("estimate" in widgets) == (mode == "live")
        assert ("torque" in widgets) == (mode in ("live", "collect"))
        assert ("markers" in widgets) == (mode != "live")
        if "markers" in widgets:
            assert widgets["markers"].content.startswith(f"{len(arm_markers)} markers")


def test_values_a_mode_does_not_show_leave_its_panel_alone(
    arm: RobotModel, arm_markers: MarkerSet
) -> None:
    with Viewer(arm, markers=arm_markers, mode="browse", port=0, start=False) as v:
        before = {k: getattr(w, "content", None) for k, w in v.panel.widgets().items()}
        v.update_estimate(ContactEstimate(0.0, np.array([0.1, 0.0, 0.5]), 0.9, "l3", "l3"))
        v.add_event(TouchEvent("start", 0.0, "l3", np.zeros(3)))
        v.set_prompt("press record")
        v.step()
        after = {k: getattr(w, "content", None) for k, w in v.panel.widgets().items()}
        assert after == before
        assert v._est_handle.visible  # the scene still shows the estimate


def test_browse_sliders_pose_the_robot_and_home_resets_them(arm: RobotModel) -> None:
    with Viewer(arm, mode="browse", port=0, start=False) as v:
        panel = v.panel
        assert isinstance(panel, P.BrowsePanel) and len(panel.sliders) == arm.n
        panel.sliders[1].value = 0.7  # type: ignore[misc]  # viser calls the callbacks
        q = v._q.peek()
        assert q is not None and np.isclose(q[1], 0.7)
        for cb in panel.home._impl.update_cb:  # a press of the Home button
            cb(None)  # type: ignore[arg-type]
        assert np.allclose([s.value for s in panel.sliders], np.clip(arm.home, -2.0, np.pi))
        q = v._q.peek()
        assert q is not None and np.allclose(q, arm.home)


def test_collect_buttons_emit_their_commands(arm: RobotModel) -> None:
    with Viewer(arm, mode="collect", port=0, start=False) as v:
        panel = v.panel
        assert isinstance(panel, P.CollectPanel)
        assert list(panel.buttons) == list(OPERATOR_COMMANDS)
        for cb in panel.buttons["redo"]._impl.update_cb:
            cb(None)  # type: ignore[arg-type]
        assert v.next_command(timeout=0) == "redo"


def test_the_marker_id_switch_hides_and_shows_the_labels(
    arm: RobotModel, arm_markers: MarkerSet
) -> None:
    with Viewer(arm, markers=arm_markers, mode="eval", port=0, start=False) as v:
        panel = v.panel
        assert isinstance(panel, P.EvalPanel)
        assert v._marker_labels and all(lab.visible for lab in v._marker_labels)
        panel.markers.show_ids.value = False  # type: ignore[misc]  # viser's setter
        assert not any(lab.visible for lab in v._marker_labels)
        panel.markers.show_ids.value = True  # type: ignore[misc]  # viser's setter
        assert all(lab.visible for lab in v._marker_labels)
