"""Which panel class shows which view mode."""

from __future__ import annotations

from ...errors import ConfigError
from ._base import VIEW_MODES, Panel, ViewMode
from ._browse import BrowsePanel
from ._collect import CollectPanel
from ._eval import EvalPanel
from ._live import LivePanel

#: the panel class of each view mode
PANELS: dict[ViewMode, type[Panel]] = {
    panel.mode: panel for panel in (BrowsePanel, CollectPanel, LivePanel, EvalPanel)
}


def view_mode(mode: str) -> ViewMode:
    """`mode` (a ViewMode or its name) as a ViewMode; ConfigError naming the valid modes when
    it is none."""
    try:
        return ViewMode(mode)
    except ValueError:
        raise ConfigError(
            f"view mode {mode!r} is not valid; choose one of {', '.join(VIEW_MODES)}"
        ) from None
