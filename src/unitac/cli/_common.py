"""Options shared by several commands: which robot, which sensor model."""

from __future__ import annotations

import argparse
import ipaddress
import sys
from collections.abc import Sequence
from pathlib import Path

from ..errors import ConfigError, joint_mismatch
from ..robots import MarkerSet, RobotModel, builtin_names, load_robot
from ..robots.profile import SENSOR_PRESETS


def add_robot_args(p: argparse.ArgumentParser, *, default: str | None = None) -> None:
    p.add_argument(
        "--robot",
        default=default,
        help=f"built-in robot name ({', '.join(builtin_names())})",
    )
    p.add_argument(
        "--description",
        metavar="PATH",
        help="robot description file instead of a built-in: MJCF (.xml), URDF or xacro",
    )
    p.add_argument(
        "--profile",
        metavar="YAML",
        help="robot profile file (description, sensor, home, regions, ...); see "
        "docs/your_own_robot.md",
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


def add_sensor_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--sensor",
        metavar="MODEL",
        help=f"simulated joint-sensor model: {'|'.join(SENSOR_PRESETS)}|FILE (JSON or YAML "
        "with the SensorModel fields); default: the robot's preset (FR3: franka, Spot: spot), "
        "else franka",
    )


def parse_xacro_args(items: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items:
        if ":=" not in item:
            raise ConfigError(f"--xacro-arg {item!r} must look like NAME:=VALUE")
        k, v = item.split(":=", 1)
        out[k.strip()] = v.strip()
    return out


def robot_given(args: argparse.Namespace) -> bool:
    """Whether the command line names a robot (--robot, --description or --profile)."""
    return bool(
        getattr(args, "robot", None)
        or getattr(args, "description", None)
        or getattr(args, "profile", None)
    )


def robot_from_args(args: argparse.Namespace) -> RobotModel:
    """The robot the command line names, with the sensor choice (--sensor) applied."""
    robot = _robot(args)
    choice = getattr(args, "sensor", None)
    prof = robot.profile
    if choice:
        robot = with_sensor(robot, choice)
    elif prof.sensor not in SENSOR_PRESETS and prof.sensor_params is None:
        robot = with_sensor(robot, prof.sensor)  # a profile's sensor file: record its fields
    return robot


def _robot(args: argparse.Namespace) -> RobotModel:
    if getattr(args, "profile", None):
        if args.description or args.robot:
            raise ConfigError("give one of --profile YAML, --description PATH, --robot NAME")
        from ..robots.profile_file import load_profile_file

        _no_description_options(args, f"--profile {args.profile}")
        return load_profile_file(args.profile)
    if args.description:
        if args.robot:
            raise ConfigError("give one of --description PATH, --robot NAME, --profile YAML")
        from ..robots.loader import load_description

        for d in args.package_path:
            if not Path(d).expanduser().is_dir():
                raise ConfigError(
                    "no such folder (a --package-path is a folder holding ROS packages)",
                    path=str(d),
                    field="--package-path",
                )
        # a path, always: never looked up as a built-in name
        return load_description(
            args.description,
            package_paths=args.package_path,
            xacro_args=parse_xacro_args(args.xacro_arg),
        )
    if not args.robot:
        raise ConfigError(
            f"give --robot NAME ({', '.join(builtin_names())}), --description PATH or "
            "--profile YAML"
        )
    _no_description_options(args, f"--robot {args.robot}")
    return load_robot(args.robot)


def _no_description_options(args: argparse.Namespace, given: str) -> None:
    """--package-path and --xacro-arg apply to --description only: refuse them elsewhere
    rather than ignore them."""
    extra = [
        opt
        for opt, val in (
            ("--package-path", getattr(args, "package_path", None)),
            ("--xacro-arg", getattr(args, "xacro_arg", None)),
        )
        if val
    ]
    if extra:
        raise ConfigError(
            f"{' and '.join(extra)} only apply with --description PATH; {given} does not take "
            "them (a profile YAML holds its own package_paths and xacro_args)"
        )


def with_sensor(robot: RobotModel, choice: str) -> RobotModel:
    """The robot with the sensor model the user chose (a preset, or a file checked now)."""
    if choice in SENSOR_PRESETS:
        return robot.with_profile(robot.profile.with_sensor(choice))
    from ..sources.sim.sensors import sensor_model_file

    params = sensor_model_file(choice).to_json()  # one-line error naming the file and field
    path = str(Path(choice).expanduser().resolve())
    return robot.with_profile(robot.profile.with_sensor(path, params=params))


def sensor_line(robot: RobotModel) -> str:
    """One line saying which sensor model the simulator uses and why."""
    prof = robot.profile
    if prof.sensor_default:
        return (
            f"sensor model: {prof.sensor} (default: robot {robot.name!r} has no sensor preset; "
            f"choose with --sensor {'|'.join(SENSOR_PRESETS)}|FILE)"
        )
    return f"sensor model: {prof.sensor}"


def print_sensor(robot: RobotModel) -> None:
    print(sensor_line(robot), file=sys.stderr, flush=True)


def robot_for_data(args: argparse.Namespace, data_paths: Sequence[str | Path]) -> RobotModel:
    """The robot of a command that reads datasets: the one the command line names, else the
    one the first dataset recorded (its ``robot_profile``; old datasets: the built-in of its
    ``robot`` name). The other datasets must be of the same robot."""
    from ..data.loader import read_dataset_json
    from ..robots.record import robot_from_profile_json

    if robot_given(args):
        robot = robot_from_args(args)
        for d in data_paths:
            name, joints = dataset_robot(d)
            if joints and tuple(joints) != tuple(robot.joint_names):
                raise ConfigError(
                    f"dataset is from robot {name!r}, not the robot given, {robot.name!r} "
                    f"({joint_mismatch(joints, robot.joint_names)}); give "
                    "the robot the data was recorded from, or none (the dataset records it)",
                    path=str(d),
                )
        return robot
    first = Path(data_paths[0])
    meta = read_dataset_json(first)
    where = str(first / "dataset.json")
    prof = meta.get("robot_profile")
    if isinstance(prof, dict):
        return robot_from_profile_json(prof, source=where)
    name = str(meta.get("robot", ""))
    if name in builtin_names():
        return load_robot(name)
    raise ConfigError(
        f"the dataset's robot {name!r} is not built in and the dataset records no robot_profile "
        "(written before profiles); give --description PATH (or --profile YAML)",
        path=where,
        field="robot",
    )


def check_same_robot(
    robot_name: str,
    joint_names: Sequence[str],
    other_name: str,
    other_joints: Sequence[str],
    *,
    what: str,
    other: str,
    path: str | None = None,
) -> None:
    """A one-line error when `what` (e.g. a bundle) and `other` (a dataset) are of different
    robots: the names or the joint lists differ."""
    if tuple(joint_names) != tuple(other_joints):
        raise ConfigError(
            f"{what} is for robot {robot_name!r}, {other} is from robot {other_name!r} "
            f"({joint_mismatch(joint_names, other_joints)}); use a {what} "
            f"trained on {other_name!r} data",
            path=path,
        )
    if robot_name and other_name and robot_name != other_name:
        raise ConfigError(
            f"{what} is for robot {robot_name!r}, {other} is from robot {other_name!r}; "
            f"use a {what} trained on {other_name!r} data",
            path=path,
        )


def robot_for_bundle(args: argparse.Namespace, bundle_path: str | Path) -> RobotModel:
    """The robot of a command that runs a bundle: the one the command line names (its joints
    must be the bundle's), else the one the bundle carries. --sensor applies to either."""
    from ..models.bundle import Bundle

    if Path(bundle_path).is_file():
        raise ConfigError(
            "is a file; a bundle is a folder (config.json + model.safetensors) from `unitac train`",
            path=str(bundle_path),
            field="--bundle",
        )
    if not Path(bundle_path).is_dir():
        raise ConfigError(
            f"no trained bundle at {bundle_path}: make one with `unitac train --data DIR --out "
            f"{bundle_path}`"
        )
    bundle = Bundle.load(bundle_path)
    if robot_given(args):
        robot = robot_from_args(args)
        check_same_robot(
            bundle.robot_name,
            bundle.joint_names,
            robot.name,
            robot.joint_names,
            what="bundle",
            other="the robot given",
            path=str(bundle_path),
        )
        return robot
    robot = bundle.robot_model()
    choice = getattr(args, "sensor", None)
    return with_sensor(robot, choice) if choice else robot


def dataset_robot(path: str | Path) -> tuple[str, tuple[str, ...]]:
    """A dataset's robot name and joint names (from its dataset.json)."""
    from ..data.loader import read_dataset_json

    meta = read_dataset_json(Path(path))
    return str(meta.get("robot", "")), tuple(meta.get("joint_names") or ())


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
    check_marker_links(ms, robot, path=path, field="markers")
    return ms


def check_marker_links(
    ms: MarkerSet, robot: RobotModel, *, path: str | None, field: str | None
) -> None:
    """Refuse a marker on a link no joint can sense or that `robot` does not have to touch
    (`ConfigError` naming the marker, the valid links, and `path`/`field` where given)."""
    for mk in ms:
        if mk.link in robot.unsensed_links:
            raise ConfigError(
                f"marker {mk.id} is on link {mk.link!r}, which no joint can sense "
                f"({robot.unsensed_links[mk.link]}); remove it or move it to one of: "
                f"{', '.join(robot.links)}",
                path=path,
                field=field,
            )
        if mk.link not in robot.links:
            raise ConfigError(
                f"marker {mk.id} is on link {mk.link!r}, not a touchable link of {robot.name!r} "
                f"({', '.join(robot.links)})",
                path=path,
                field=field,
            )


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
