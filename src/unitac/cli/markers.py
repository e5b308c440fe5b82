"""``unitac markers``: a marker layout (paper or random) for a robot, as a table and JSON file."""

from __future__ import annotations

import argparse

from ..robots.layouts import LAYOUTS, make_layout
from ._common import add_robot_args, robot_from_args


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "markers",
        help="make a marker layout (the paper's, or N random points) and write it as JSON",
        description="Make the markers the toucher presses during collection. --layout paper "
        "gives the paper's layout (Spot: 104 on body faces and arm; FR3: 10 over all links); "
        "--n N gives N area-uniform random points on the chosen --links/--regions. Prints a "
        'per-region table; --out FILE writes {"markers": [{id, link, region, point, normal}]} '
        "(point and outward normal in the link frame, metres).",
    )
    add_robot_args(p, default=None)
    p.add_argument(
        "--layout", choices=LAYOUTS, default=None, help="paper (default) or random (with --n)"
    )
    p.add_argument("--n", type=int, default=None, metavar="N", help="number of random markers")
    p.add_argument("--links", nargs="+", metavar="LINK", help="random markers only on these links")
    p.add_argument(
        "--regions", nargs="+", metavar="REGION", help="random markers only in these regions"
    )
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--out", metavar="FILE", help="write the markers to this JSON file")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    robot = robot_from_args(args)
    layout = args.layout or ("random" if args.n is not None else "paper")
    markers = make_layout(
        robot, layout, n=args.n, links=args.links, regions=args.regions, seed=args.seed
    )
    counts = markers.region_counts()
    print(f"{robot.name}: {len(markers)} markers, layout {layout}, seed {args.seed}")
    print(f"  {'region':16s} {'markers':>7s}")
    for region in [r for r in robot.regions if r in counts] + sorted(
        set(counts) - set(robot.regions)
    ):
        print(f"  {region:16s} {counts[region]:7d}")
    if args.out:
        from ..data.outputs import check_output_file, json_has_keys

        # replace only a marker file (ours or the user's own marker file), never another file
        check_output_file(args.out, kind="a marker file", is_ours=json_has_keys("markers"))
        markers.save(args.out)
        print(f"wrote {args.out}")
    return 0
