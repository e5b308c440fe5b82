"""Force from the arm's physics against the learned force head (issue 11, item 2), fixed-base arms.

    .venv/bin/python benchmarks/jacobian_force.py runs/demo/fr3 [--bundle B] [--every 3]

Trains `unitac` on the configuration split (or loads --bundle, trained on that split), then on
the held-out contact frames with |f| >= 1 N prints the median |f̂ − f| / |f| [%] of:

- ``head``: the bundle's force head (`Prediction.force`);
- ``LS true point``: f = argmin |J_p(q)ᵀ f + Δτ| at the true contact point (an upper bound: what
  the physics gives when the point is right), Δτ = τ − τ_rest [Nm];
- ``LS nearest``: the same at the surface point nearest to the estimated point;
- ``LS best-residual``: at the one of the K surface points nearest to the estimate whose
  least-squares residual is smallest (a local model-based search), and its point error [cm].

Static equilibrium: τ = g(q) − J_pᵀ f, so Δτ = −J_pᵀ f (DESIGN.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np


def _ls(jac: Any, dtau: Any) -> tuple[Any, float]:
    """f (3,) [N] minimising |Jᵀ f + Δτ|, and the residual norm [Nm]."""
    f, *_ = np.linalg.lstsq(jac.T, -dtau, rcond=None)
    return f, float(np.linalg.norm(jac.T @ f + dtau))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("dir", type=Path)
    ap.add_argument("--bundle", type=Path, default=None)
    ap.add_argument("--every", type=int, default=3, help="every k-th held-out contact frame")
    ap.add_argument("--k", type=int, default=40, help="surface points searched (best-residual)")
    args = ap.parse_args()
    from unitac.models.bundle import Bundle
    from unitac.models.frames import load_training_data, rest_torques
    from unitac.models.splits import make_split
    from unitac.models.train import TrainOptions, train
    from unitac.robots import load_robot

    data = load_training_data([args.dir / "data_instance0", args.dir / "data_instance1"])
    fr, robot = data.frames, load_robot(data.robot)
    if robot.floating_base:
        raise SystemExit("a fixed-base arm only (Spot's force: benchmarks/leg_wrench_force.py)")
    tare = rest_torques(fr)
    sp = make_split(fr, "configuration", seed=0)
    if args.bundle is not None:
        b = Bundle.load(args.bundle)
    else:
        b = train("unitac", fr.subset(sp.train), robot=robot, markers=data.markers,
                  options=TrainOptions(seed=0))  # fmt: skip
    te, tt = fr.subset(sp.test), tare[sp.test]
    pred = b.predict(te.q, te.tau, tare=tt, t=te.t, episode=te.episode)
    if pred.force is None:
        raise SystemExit("the bundle has no force head")
    surf = robot.sample_surface(1500, rng=np.random.default_rng(0))
    f_true = np.asarray(te.f_base)
    fn = np.linalg.norm(np.nan_to_num(f_true), axis=1)
    rows = np.nonzero(te.contact & (fn >= 1.0))[0][:: args.every]
    err: dict[str, list[float]] = {k: [] for k in ("head", "LS true point", "LS nearest",
                                                   "LS best-residual")}  # fmt: skip
    p_err: list[float] = []
    cache: dict[int, tuple[Any, Any]] = {}
    for i in rows:
        ep = int(te.episode[i])
        if ep not in cache:  # the posture barely moves within a recording
            cache[ep] = (
                np.array([robot.point_base(s.link, s.p_link, te.q[i]) for s in surf]),
                np.stack([robot.point_jacobian(s.link, s.p_link, te.q[i]) for s in surf]),
            )
        pts, jacs = cache[ep]
        dtau = te.tau[i] - tt[i]
        rot, pos = robot.link_pose(str(te.link[i]), te.q[i])
        j_true = robot.point_jacobian(str(te.link[i]), rot.T @ (te.p_base[i] - pos), te.q[i])
        order = np.argsort(np.sum((pts - pred.p_base[i]) ** 2, axis=1))[: args.k]
        fits = [_ls(jacs[j], dtau) for j in order]
        best = int(np.argmin([r for _, r in fits]))
        for name, f in (
            ("head", pred.force[i]),
            ("LS true point", _ls(j_true, dtau)[0]),
            ("LS nearest", fits[0][0]),
            ("LS best-residual", fits[best][0]),
        ):
            err[name].append(float(np.linalg.norm(f - f_true[i]) / fn[i]))
        p_err.append(float(np.linalg.norm(pts[order[best]] - te.p_base[i])))
    net_err = np.linalg.norm(pred.p_base[rows] - te.p_base[rows], axis=1)
    print(f"{data.robot}: {len(rows)} held-out contact frames (configuration split, |f| >= 1 N)")
    for name, v in err.items():
        print(f"  {name:18s} median force error {100 * np.median(v):5.1f} %")
    print(f"  point error: network {100 * net_err.mean():.1f} cm, best-residual "
          f"{100 * np.mean(p_err):.1f} cm")  # fmt: skip


if __name__ == "__main__":
    main()
