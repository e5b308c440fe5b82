"""``--realtime enforce|ignore`` for the commands that open a Franka (collect, live, react).

Default (option left out): ``ignore`` when the command only reads states (collect, live,
react --dry-run), ``enforce`` when it moves the arm (react). Why: reading states does not need
a realtime kernel, and refusing to connect on the first line of a first session, on the stock
kernel most lab PCs run, teaches nothing; commanding motions does need one (libfranka stops a
motion with ``communication_constraints_violation`` when its 1 kHz cycle is late), so there
the bindings' own default stands unless the user says otherwise.
"""

from __future__ import annotations

import argparse

from ..sources.franka import REALTIME


def add_realtime_arg(p: argparse.ArgumentParser) -> None:
    """Add ``--realtime`` to a command that can open a Franka."""
    p.add_argument(
        "--realtime",
        choices=REALTIME,
        default=None,
        help="Franka: libfranka realtime scheduling (default: ignore when only reading states, "
        "enforce when moving the arm; enforce needs a PREEMPT_RT kernel)",
    )


def realtime_of(args: argparse.Namespace, *, moving: bool) -> str:
    """The realtime setting for this command: the option, or the default explained above."""
    value = getattr(args, "realtime", None)
    if value is not None:
        return str(value)
    return "enforce" if moving else "ignore"
