"""Options of the commands that open a real robot (collect, live, react, blocks).

``--spot-stream auto|on|off``: Spot joint states from the robot-state stream where the robot
offers it (auto), only from it (on), or by polling (off). See `unitac.sources.spot_stream`.

``--realtime enforce|ignore`` (also spelled ``--franka-realtime``) for the commands that open a
Franka (collect, react, blocks; live, whose ``--realtime`` already paces a replay, takes
``--franka-realtime``).

Default (option left out): ``ignore`` when the command only reads states (collect, live,
react --dry-run), ``enforce`` when it moves the arm (react). Why: reading states does not need
a realtime kernel, and refusing to connect on the first line of a first session, on the stock
kernel most lab PCs run, teaches nothing; commanding motions does need one (libfranka stops a
motion with ``communication_constraints_violation`` when its 1 kHz cycle is late), so there
the bindings' own default stands unless the user says otherwise.
"""

from __future__ import annotations

import argparse
from typing import Any

from ..sources.franka import REALTIME

STREAM_MODES = ("auto", "on", "off")


def add_hardware_args(p: argparse.ArgumentParser) -> None:
    """Add ``--realtime`` and ``--spot-stream`` to a command that can open a real robot."""
    add_realtime_arg(p)
    p.add_argument(
        "--spot-stream",
        choices=STREAM_MODES,
        default="auto",
        help="Spot: joint states from the robot-state stream where licensed (auto, default), "
        "only from it (on), or by polling (off)",
    )


def open_spot(args: argparse.Namespace, robot: Any, host: str, rate_hz: float | None) -> Any:
    """The Spot joint-state source of a command: stream or polling, per ``--spot-stream``."""
    from ..sources.spot_stream import open_spot_source

    kw = {"rate_hz": rate_hz} if rate_hz else {}
    stream = str(getattr(args, "spot_stream", "auto"))
    return open_spot_source(robot, host, stream=stream, echo=print, **kw)


def add_realtime_arg(p: argparse.ArgumentParser) -> None:
    """Add ``--realtime`` / ``--franka-realtime`` to a command that can open a Franka (only the
    second where the command has its own ``--realtime``)."""
    names = ["--franka-realtime"]
    if "--realtime" not in p._option_string_actions:
        names.insert(0, "--realtime")
    p.add_argument(
        *names,
        dest="franka_realtime",
        choices=REALTIME,
        default=None,
        help="Franka: libfranka realtime scheduling (default: ignore when only reading states, "
        "enforce when moving the arm; enforce needs a PREEMPT_RT kernel)",
    )


def realtime_of(args: argparse.Namespace, *, moving: bool) -> str:
    """The realtime setting for this command: the option, or the default explained above."""
    value = getattr(args, "franka_realtime", None)
    if value is not None:
        return str(value)
    return "enforce" if moving else "ignore"
