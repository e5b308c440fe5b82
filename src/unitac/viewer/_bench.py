"""What the viewer costs the producer, and what one drawing tick costs the viewer's thread.

    python -m unitac.viewer._bench [--robot spot_arm] [--frames 20000]

Producer side: `Viewer.update_frame` / `update_estimate` per call, against the baseline of a
naive viewer that sends a pose to the browser from the producer's thread on every frame (one
viser handle update per link). Viewer side: `Viewer.step` (poses of every link, the estimate,
the torque plot) per tick. Prints one line per figure.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ..types import ContactEstimate, JointFrame


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m unitac.viewer._bench")
    from ..robots.builtin import SHOWCASE_ROBOT

    p.add_argument("--robot", default=SHOWCASE_ROBOT)
    p.add_argument("--frames", type=int, default=20000)
    args = p.parse_args(argv)
    from ..robots import load_robot
    from ..robots.layouts import paper_layout
    from .viewer import Viewer

    robot = load_robot(args.robot)
    markers = paper_layout(robot)
    n = args.frames
    with Viewer(robot, markers=markers, mode="live", port=0) as v:
        q, tau = robot.home.copy(), np.zeros(robot.n)
        frames = [JointFrame(k * 0.001, q, tau) for k in range(n)]
        est = [
            ContactEstimate(k * 0.001, np.array([0.1, 0.0, 0.1]), 0.9, robot.links[0], None)
            for k in range(n)
        ]
        t0 = time.perf_counter()
        for fr in frames:
            v.update_frame(fr)
        t1 = time.perf_counter()
        for e in est:
            v.update_estimate(e)
        t2 = time.perf_counter()
        # baseline: a viewer that pushes every frame's poses to the browser on the caller's thread
        handles = list(v._frames.values())
        wxyz, pos = v._poses.poses(q)
        m = max(n // 20, 1)
        t3 = time.perf_counter()
        for _ in range(m):
            wxyz, pos = v._poses.poses(q)
            for k, h in enumerate(handles):
                h.wxyz = wxyz[k]
                h.position = pos[k]
        t4 = time.perf_counter()
        v.wait_until_drawn(frames=3)
        ticks = []
        for k in range(100):
            v.update_frame(JointFrame(100.0 + 0.02 * k, robot.home + 0.001 * k, tau + 0.01 * k))
            v.update_estimate(ContactEstimate(0.0, np.array([0.1, 0.0, 0.1 + 0.001 * k]), 0.9))
            a = time.perf_counter()
            v.step()
            ticks.append(time.perf_counter() - a)
        print(f"robot {robot.name}: {len(v._frames)} link frames, {len(markers)} markers")
        print(f"update_frame: {1e6 * (t1 - t0) / n:.2f} us/call ({n} calls)")
        print(f"update_estimate: {1e6 * (t2 - t1) / n:.2f} us/call ({n} calls)")
        print(
            "baseline, poses sent from the producer each frame: "
            f"{1e6 * (t4 - t3) / m:.1f} us/frame ({m} frames)"
        )
        print(
            f"step (viewer thread): median {1e3 * float(np.median(ticks)):.2f} ms, "
            f"p90 {1e3 * float(np.percentile(ticks, 90)):.2f} ms over 100 ticks"
        )
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
