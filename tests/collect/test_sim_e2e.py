"""The collector on the real simulator: two robot instances, marker and point touches."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from unitac.collect import CollectionConfig, CollectionSession, ProtocolSpec, SimRecorder
from unitac.data import load_dataset, load_datasets
from unitac.models.splits import make_split
from unitac.robots import MarkerSet, RobotModel
from unitac.sources.sim import SimSource


def _collect(fr3: RobotModel, markers: MarkerSet, out: Path, instance: int) -> None:
    spec = ProtocolSpec("e2e", configurations=2, rate_hz=30.0, duration_s=1.5, points=1)
    sim = SimSource(fr3, rate_hz=spec.rate_hz, seed=4, instance=instance)
    cfg = CollectionConfig(
        out=out, spec=spec, markers=markers, seed=4, instance=instance, marker_ids=(0, 1)
    )
    CollectionSession(fr3, SimRecorder(sim), cfg).run()


def test_two_instances_on_the_simulator(
    fr3: RobotModel, fr3_markers: MarkerSet, tmp_path: Path
) -> None:
    _collect(fr3, fr3_markers, tmp_path / "i0", 0)
    _collect(fr3, fr3_markers, tmp_path / "i1", 1)
    d0 = load_dataset(tmp_path / "i0")
    assert d0.meta["source"] and d0.meta["instance"] == 0
    assert len(d0.episodes) == 2 * (1 + 2 + 1)
    fa = load_datasets([tmp_path / "i0", tmp_path / "i1"])
    assert set(np.unique(fa.instance)) == {0, 1}
    free = fa.kind == "no_contact"
    assert not fa.contact[free].any()
    touched = fa.kind != "no_contact"
    assert fa.contact[touched].mean() > 0.3  # the toucher presses for most of a recording
    # labelled contact points lie near the target point moved by forward kinematics
    for e, info in enumerate(fa.episodes):
        sel = (fa.episode == e) & fa.contact
        if not sel.any():
            continue
        tgt = info.target
        assert tgt is not None
        q = fa.q[sel][0]
        p_fk = fr3.point_base(tgt["link"], np.asarray(tgt["p_link"]), q)
        assert np.linalg.norm(fa.p_base[sel] - p_fk, axis=1).max() < 0.03
        assert fa.link[sel][0] == tgt["link"]
    # the same protocol on another robot instance gives other torques
    a = fa.tau[(fa.instance == 0) & free]
    b = fa.tau[(fa.instance == 1) & free]
    assert np.abs(a.mean(axis=0) - b.mean(axis=0)).max() > 1e-3
    frames = fa
    s = make_split(frames, "instance")
    assert s.train.size and s.test.size and (frames.instance[s.test] == 1).all()
    s = make_split(frames, "points")
    assert s.test.size and (frames.marker[s.test] == -1).all()
