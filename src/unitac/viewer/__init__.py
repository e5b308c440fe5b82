"""The web viewer (viser): the robot, its markers, the collection target and the live touch.

Start one with `Viewer(robot, markers=..., mode="browse" | "collect" | "live" | "eval")`, hand it
values from any thread (`update_frame`, `update_estimate`, `add_event`, `set_target`,
`show_eval`) and open `viewer.url` in a browser. See ``docs/viewer.md``.
"""

from ._browser import BrowserError as BrowserError
from ._browser import HeadlessBrowser as HeadlessBrowser
from ._browser import find_chromium as find_chromium
from ._browser import open_viewer as open_viewer
from ._browser import read_png as read_png
from ._browser import screenshot as screenshot
from ._geometry import GeomShape as GeomShape
from ._geometry import LinkPoses as LinkPoses
from ._geometry import robot_shapes as robot_shapes
from ._slot import LatestValue as LatestValue
from ._trace import TorqueTrace as TorqueTrace
from .eval_view import EvalView as EvalView
from .eval_view import eval_view_from_json as eval_view_from_json
from .eval_view import load_eval_report as load_eval_report
from .panels import OPERATOR_COMMANDS as OPERATOR_COMMANDS
from .panels import VIEW_MODES as VIEW_MODES
from .stream import ViewedSource as ViewedSource
from .stream import live_callbacks as live_callbacks
from .viewer import DEFAULT_HOST as DEFAULT_HOST
from .viewer import DEFAULT_PORT as DEFAULT_PORT
from .viewer import TargetState as TargetState
from .viewer import Viewer as Viewer
