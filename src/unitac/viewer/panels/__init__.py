"""The viewer's side panels: one class per view mode under a small base (`Panel`).

`PANELS` maps each `ViewMode` to its class; `view_mode` checks a mode given as text.
"""

from ._base import JOINT_PALETTE as JOINT_PALETTE
from ._base import VIEW_MODES as VIEW_MODES
from ._base import Panel as Panel
from ._base import PanelContext as PanelContext
from ._base import ViewMode as ViewMode
from ._browse import BrowsePanel as BrowsePanel
from ._collect import OPERATOR_COMMANDS as OPERATOR_COMMANDS
from ._collect import CollectPanel as CollectPanel
from ._eval import EvalPanel as EvalPanel
from ._folders import MarkersFolder as MarkersFolder
from ._folders import TorqueFolder as TorqueFolder
from ._live import LivePanel as LivePanel
from ._registry import PANELS as PANELS
from ._registry import view_mode as view_mode
