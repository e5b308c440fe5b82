"""Can a press on a button be decided from the joint torques at all? (issue 11, item 4)

    .venv/bin/python benchmarks/button_decidable.py --bundle B [--robot fr3]
        [--region green_button] [--forces 5 15 25] [--scan fr3_link2 fr3_link3 fr3_link4]

For a press at the centre of a region of the robot's built-in map (the surface sample of the
bundle's refiner nearest to the region's centre) at the simulator's posture, with a force of
5-25 N along the inward normal or along a friction-cone edge (mu of the refiner), the torques
it gives (tau_ext = -J^T f, noise-free) are fitted at every surface candidate by the
refiner's cone NNLS, whitened by the bundle's torque noise sigma (its detector's rest sigma)
and over the refiner's model-error variance (1 + gamma^2 |tau|^2): the whole-surface
posterior of `unitac.models.refine.WholePosterior`. Printed per force: the press's SNR
(|tau_ext / sigma|, the refiner refines from its `min_snr`), the candidates whose torques
match within the noise (cost - min cost <= 4 and <= 9.2, the 86 % and 99 % likelihood-ratio
bounds of a 2-D location), the share of them inside the region (its 12 cm ball) and within
12 cm of the true point, and the posterior mass in the region at T 1 and at the bundle's
physics temperature (uniform prior: the physics alone).

``--scan LINK...``: the same for a 15 N inward press at every candidate on those links: per
link the candidates whose 12 cm ball holds >= 0.9 of the posterior (a button centred there
would be decided from the torques), and the best ones with their p.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from unitac.behaviors.physics_confidence import candidate_labels
from unitac.behaviors.regions import builtin_region_map
from unitac.models.bundle import Bundle
from unitac.models.refine import bundle_refiner
from unitac.sources.sim.source import SimSource


def _weights(cost: np.ndarray, temperature: float) -> np.ndarray:
    e = -(cost - np.min(cost, axis=-1, keepdims=True)) / (2.0 * temperature)
    w = np.exp(e)
    out: np.ndarray = w / w.sum(axis=-1, keepdims=True)
    return out


def _costs(ref: Any, geom: Any, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Whole-surface cost (B, M) of torques tau (B, n) and their SNR (B,)."""
    fits = ref.localizer.candidate_fits(None, tau, weights=ref.weights, geometry=geom)
    var = 1.0 + ref.config.model_error**2 * fits.norm2
    cost: np.ndarray = fits.res2 / var[:, None]
    snr: np.ndarray = np.linalg.norm(tau * ref.weights, axis=1)
    return cost, snr


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bundle", type=Path, required=True)
    ap.add_argument("--region", default="green_button")
    ap.add_argument("--forces", type=float, nargs="+", default=[5.0, 15.0, 25.0])
    ap.add_argument("--scan", nargs="*", default=[])
    ap.add_argument("--seed", type=int, default=3)
    args = ap.parse_args(argv)
    b = Bundle.load(args.bundle)
    robot = b.robot_model()
    ref = bundle_refiner(b)
    t_phys = float(b.config.get("physics_confidence", {}).get("temperature", 1.0))
    q = SimSource(robot, seed=args.seed).config.q_target
    cls = builtin_region_map(robot.name).bind(robot)
    labels = candidate_labels(b)
    geom = ref.localizer.geometry(q[None])
    p_c = geom.p_base[0]  # (M, 3) base frame
    found = cls.classify_many(p_c, q, [str(x) for x in labels])
    in_reg = np.array([r is not None and r.name == args.region for r in found])
    if not in_reg.any():
        raise SystemExit(f"no candidate in {args.region}")
    region = next(r for r in cls.map.regions if r.name == args.region)
    rot, pos = robot.link_pose(region.link, q)
    centre = rot @ np.asarray(region.shape.center) + pos  # type: ignore[union-attr]
    m0 = int(np.argmin(np.linalg.norm(p_c - centre, axis=1)))
    print(
        f"{args.region} on {region.link}: centre {np.round(centre, 3)} m, nearest candidate "
        f"{m0} {100 * np.linalg.norm(p_c[m0] - centre):.1f} cm off; {int(in_reg.sum())} of "
        f"{len(p_c)} candidates inside; sigma {np.round(1 / ref.weights, 4)} Nm; "
        f"gamma {ref.config.model_error}; min_snr {ref.config.min_snr}"
    )
    a = geom.a[0]  # (M, K, n) torques per unit force along each cone edge
    print(
        "\n| force | direction | SNR | matching (cost <= 4) | inside region | within 12 cm | "
        "matching (<= 9.2) | inside | within 12 cm | p region T 1 | p region T "
        f"{t_phys:g} |\n|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    )
    near = np.linalg.norm(p_c - p_c[m0], axis=1) <= 0.12
    for f in args.forces:
        for name, tau in (
            ("normal", f * a[m0].mean(axis=0) / np.linalg.norm(geom.e_base[0, m0].mean(axis=0))),
            ("cone edge", f * a[m0, 0]),
        ):
            cost, snr = _costs(ref, geom, tau[None])
            c = cost[0] - cost[0].min()
            cells = []
            for bound in (4.0, 9.2):
                ok = c <= bound
                cells += [
                    f"{int(ok.sum())}",
                    f"{100 * np.mean(in_reg[ok]):.0f} %",
                    f"{100 * np.mean(near[ok]):.0f} %",
                ]
            p1 = float(_weights(cost[0], 1.0)[in_reg].sum())
            pt = float(_weights(cost[0], t_phys)[in_reg].sum())
            print(
                f"| {f:g} N | {name} | {snr[0]:.1f} | {' | '.join(cells)} | {p1:.2f} | {pt:.2f} |"
            )
    for link in args.scan:
        idx = np.flatnonzero(np.array([cand_link(b, i) == link for i in range(len(p_c))]))
        if idx.size == 0:
            print(f"{link}: no candidate")
            continue
        taus = 15.0 * a[idx].mean(axis=1)
        ps, snrs = [], []
        for lo in range(0, idx.size, 64):
            cost, snr = _costs(ref, geom, taus[lo : lo + 64])
            w = _weights(cost, t_phys)
            for j, m in enumerate(idx[lo : lo + 64]):
                ball = np.linalg.norm(p_c - p_c[m], axis=1) <= 0.12
                ps.append(float(w[j, ball].sum()))
            snrs.extend(snr.tolist())
        pa, sa = np.array(ps), np.array(snrs)
        best = np.argsort(-pa)[:3]
        desc = "; ".join(
            f"{np.round(p_c[idx[j]], 3)} m p {pa[j]:.2f} SNR {sa[j]:.0f}" for j in best
        )
        print(
            f"\n{link}: {idx.size} candidates, 15 N inward: p of a 12 cm ball centred there "
            f"(T {t_phys:g}) median {np.median(pa):.2f}, >= 0.9 at {int(np.sum(pa >= 0.9))} "
            f"({100 * np.mean(pa >= 0.9):.0f} %); SNR median {np.median(sa):.0f}; best: {desc}"
        )
    return 0


def cand_link(bundle: Bundle, i: int) -> str:
    cs = bundle._surface()
    return str(cs.links[int(cs.link_index[i])])


if __name__ == "__main__":
    raise SystemExit(main())
