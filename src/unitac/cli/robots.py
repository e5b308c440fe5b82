"""``unitac robots``: the built-in robots (or one loaded description) with DoF, joints, regions."""

from __future__ import annotations

import argparse

from ..robots import RobotModel, builtin_names, load_robot
from ._common import add_robot_args, robot_from_args, robot_given, sensor_line


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "robots",
        help="list robots: DoF, joints, touch links and regions",
        description="List the built-in robots, or show one robot (--robot NAME) or a robot "
        "description file (--description PATH) with its joints, links and regions.",
    )
    add_robot_args(p)
    p.set_defaults(func=run)


def describe(robot: RobotModel) -> str:
    """A few lines about a robot: DoF, base, mass, joints with limits, touch links, regions."""
    base = "floating" if robot.floating_base else "fixed"
    lines = [
        f"{robot.name}: {robot.n} DoF, {base} base {robot.base_link!r}, "
        f"total mass {robot.total_mass:.2f} kg",
    ]
    if robot.spec.description:
        lines.append(f"  {robot.spec.description}")
    units = robot.joint_units
    kinds = " and ".join(u for u in ("rad", "m") if u in units)
    lines.append(f"  joints (SDK order, limits in {kinds}):")
    for name, (lo, hi), unit in zip(robot.joint_names, robot.joint_limits, units, strict=True):
        lines.append(f"    {name:12s} [{lo:+.4f}, {hi:+.4f}] {unit}")
    lines.append(f"  touch links ({len(robot.links)}): {' '.join(robot.links)}")
    unsensed = robot.unsensed_links
    if unsensed:
        n = len(unsensed)
        lines.append(f"  links no joint can sense ({n}; no markers, points or touches):")
        lines += [f"    {link}: {why}" for link, why in unsensed.items()]
        path = robot.profile.description.path or ""
        if robot.base_link in unsensed and path.endswith((".urdf", ".xacro")):
            lines.append(
                "    (a robot that stands on its legs is not bolted down: load it with "
                "--xacro-arg floating:=true)"
            )
    lines.append(f"  regions ({len(robot.regions)}): {' '.join(robot.regions)}")
    postures = robot.spec.extra.get("postures")
    if isinstance(postures, dict):
        lines.append(f"  postures: {' '.join(postures)}")
    prof = robot.profile
    lines.append(
        f"  profile: {sensor_line(robot)}; rate {prof.rate_hz:g} Hz; actions {prof.actions}; "
        f"executor {prof.executor}; region map {prof.region_map or 'none (give --map)'}"
    )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    if robot_given(args):
        print(describe(robot_from_args(args)))
        return 0
    names = builtin_names()
    print(f"{'robot':10s} {'DoF':>3s}  {'base':8s} {'mass kg':>7s}  joints / regions")
    for name in names:
        r = load_robot(name)
        base = "floating" if r.floating_base else "fixed"
        print(
            f"{name:10s} {r.n:3d}  {base:8s} {r.total_mass:7.2f}  joints: {' '.join(r.joint_names)}"
        )
        print(f"{'':33s}regions: {' '.join(r.regions)}")
        for link, why in r.unsensed_links.items():
            print(f"{'':33s}not sensed: {link} ({why})")
    print(
        f"{len(names)} built-in robots; details: unitac robots --robot NAME; "
        "a description file: unitac robots --description PATH [--package-path DIR]"
    )
    return 0
