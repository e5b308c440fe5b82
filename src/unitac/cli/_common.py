"""Options shared by several commands."""

from __future__ import annotations

import argparse
import ipaddress

from ..errors import ConfigError
from ..robots import MarkerSet, RobotModel, load_robot


def add_robot_args(p: argparse.ArgumentParser, *, default: str | None = None) -> None:
    p.add_argument("--robot", default=default, help="built-in robot name (fr3, spot_arm)")
    p.add_argument(
        "--description",
        metavar="PATH",
        help="robot description file instead of a built-in: MJCF (.xml), URDF or xacro",
    )
    p.add_argument(
        "--package-path",
        metavar="DIR",
        action="append",
        default=[],
        help=(
            "folder holding ROS packages (or a package itself), to resolve package:// "
            "and $(find); repeatable"
        ),
    )
    p.add_argument(
        "--xacro-arg",
        metavar="NAME:=VALUE",
        action="append",
        default=[],
        help="xacro argument; repeatable",
    )


def parse_xacro_args(items: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items:
        if ":=" not in item:
            raise ConfigError(f"--xacro-arg {item!r} must look like NAME:=VALUE")
        k, v = item.split(":=", 1)
        out[k.strip()] = v.strip()
    return out


def robot_from_args(args: argparse.Namespace) -> RobotModel:
    if args.description:
        return load_robot(
            args.description,
            package_paths=args.package_path,
            xacro_args=parse_xacro_args(args.xacro_arg),
        )
    if not args.robot:
        raise ConfigError("give --robot NAME (fr3, spot_arm) or --description PATH")
    return load_robot(args.robot)


def load_markers(path: str, robot: RobotModel) -> MarkerSet:
    """A marker file for `robot`: refused when its ``robot`` field names another robot, or a
    marker sits on a link the robot does not have (`ConfigError` naming the file and field)."""
    ms = MarkerSet.load(path)
    if ms.robot and ms.robot != robot.name:
        raise ConfigError(
            f"the markers are for robot {ms.robot!r}, not {robot.name!r} (write a marker file "
            f"for {robot.name!r} with `unitac markers`)",
            path=path,
            field="robot",
        )
    for mk in ms:
        if mk.link not in robot.links:
            raise ConfigError(
                f"marker {mk.id} is on link {mk.link!r}, not a touchable link of {robot.name!r} "
                f"({', '.join(robot.links)})",
                path=path,
                field="markers",
            )
    return ms


def is_loopback(host: str) -> bool:
    """Whether `host` (an address or ``localhost``) only accepts connections from this machine."""
    if host.strip().lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False  # a host name: it may resolve to any interface


def check_bind_host(host: str, *, allow_remote: bool, command: str) -> str | None:
    """Refuse to serve the viewer beyond this machine unless `allow_remote`; returns the warning
    to print when it does. The viewer has no authentication, and its controls (collection
    Record/Next/Redo) would be open to anyone who can reach the port."""
    if is_loopback(host):
        return None
    if not allow_remote:
        raise ConfigError(
            f"--host {host} would serve the viewer, with its controls and no authentication, "
            "to other machines; add --allow-remote to do so on purpose (default: 127.0.0.1)",
            field="host",
        )
    return (
        f"unitac {command}: warning: listening on {host}: anyone who can reach this port can "
        "see the robot and use the viewer's controls (no authentication)"
    )
