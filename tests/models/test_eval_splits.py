"""Metrics on known predictions, the splits, frames from the dataset format, rest torques."""

from __future__ import annotations

import numpy as np
import pytest

from unitac.errors import ConfigError, DatasetError, UnknownNameError
from unitac.models.bundle import Prediction
from unitac.models.evaluate import CURVE_EPS_M, score
from unitac.models.frames import LabeledFrames, rest_torques
from unitac.models.splits import SPLITS, available_splits, make_split


def test_score_known_errors(arm_frames: LabeledFrames) -> None:
    f = arm_frames
    c = f.contact
    p = np.nan_to_num(f.p_base).copy()
    offsets = np.zeros(len(f))
    offsets[c] = np.linspace(0.0, 0.2, int(c.sum()))  # errors 0..20 cm along x
    p[:, 0] += offsets
    det = c.copy()
    det[np.nonzero(c)[0][:10]] = False  # 10 misses
    det[np.nonzero(~c)[0][:5]] = True  # 5 false alarms
    m = score(Prediction(p, det.astype(float)), f, eps_m=0.12, regions=f.region)
    err = offsets[c]
    assert m.n_contact == int(c.sum())
    assert m.l2_cm == pytest.approx(100 * err.mean())
    assert m.acc == pytest.approx(100 * np.mean(err <= 0.12))
    tp = int(c.sum()) - 10
    assert m.precision == pytest.approx(100 * tp / (tp + 5))
    assert m.recall == pytest.approx(100 * tp / int(c.sum()))
    assert len(m.curve_acc) == len(CURVE_EPS_M)
    assert m.curve_acc[0] <= m.curve_acc[10] <= m.curve_acc[-1] == 100.0
    assert set(m.per_region) == set(np.unique(f.region[c]).tolist())
    assert sum(d["frames"] for d in m.per_region.values()) == m.n_contact
    with pytest.raises(ConfigError, match="eps must be > 0"):
        score(Prediction(p, det.astype(float)), f, eps_m=0.0)


def _two_instances(f: LabeledFrames) -> LabeledFrames:
    other = f.with_(instance=np.ones(len(f), dtype=np.int64), episode=f.episode + 10_000)
    pts = f.subset(f.kind == "marker").with_(
        kind=np.full(int(np.sum(f.kind == "marker")), "point"),
        marker=np.full(int(np.sum(f.kind == "marker")), -1),
    )
    pts = pts.with_(episode=pts.episode + 20_000)
    return LabeledFrames.concat([f, other, pts])


def test_splits_hold_out_what_they_say(arm_frames: LabeledFrames) -> None:
    f = _two_instances(arm_frames)
    assert available_splits(f) == list(SPLITS)
    for name in SPLITS:
        s = make_split(f, name, seed=1)
        assert len(np.intersect1d(s.train, s.test)) == 0
        assert np.all(f.kind[s.train] != "point")
        assert np.all(f.instance[s.train] == 0)
    s = make_split(f, "random", seed=1)
    assert abs(len(s.test) - 0.2 * (len(s.test) + len(s.train))) <= 1
    s = make_split(f, "configuration", seed=1)
    assert not set(f.configuration[s.test]) & set(f.configuration[s.train])
    s = make_split(f, "instance")
    assert np.all(f.instance[s.test] == 1)
    s = make_split(f, "points")
    assert np.all(f.kind[s.test] == "point")
    np.testing.assert_array_equal(
        make_split(f, "random", seed=3).test, make_split(f, "random", seed=3).test
    )


def test_split_errors(arm_frames: LabeledFrames) -> None:
    with pytest.raises(
        UnknownNameError, match=r"unknown split 'frames'; available split names: \[configuration"
    ):
        make_split(arm_frames, "frames")
    with pytest.raises(DatasetError, match="needs frames of robot instance 1"):
        make_split(arm_frames, "instance")
    with pytest.raises(DatasetError, match="needs 'point' episodes"):
        make_split(arm_frames, "points")
    assert available_splits(arm_frames) == ["random", "configuration"]


def test_rest_torques_are_the_no_contact_mean(arm_frames: LabeledFrames) -> None:
    f = arm_frames
    tare = rest_torques(f)
    for c in np.unique(f.configuration)[:3]:
        sel = f.configuration == c
        ref = f.tau[sel & (f.kind == "no_contact")].mean(axis=0)
        np.testing.assert_allclose(tare[sel], np.broadcast_to(ref, tare[sel].shape))
    # without a no-contact episode: the episode's own untouched frames
    m = f.subset(f.kind == "marker")
    g = m.subset(m.episode == m.episode[0])
    contact = g.contact.copy()
    contact[:3] = False
    g = g.with_(contact=contact)
    np.testing.assert_allclose(rest_torques(g)[-1], g.tau[:3].mean(axis=0))
    with pytest.raises(DatasetError, match="has no frame at rest to tare from"):
        rest_torques(f.subset(f.kind == "marker"))


def test_frames_from_dataset_arrays(arm_frames: LabeledFrames) -> None:
    f = arm_frames
    codes = {"no_contact": 0, "marker": 1, "point": 2}
    links = ("l1", "l2", "l3", "l4")
    doc = {
        "q": f.q,
        "tau": f.tau,
        "contact": f.contact,
        "p_base": f.p_base,
        "marker": f.marker,
        "configuration": f.configuration,
        "episode": f.episode,
        "instance": f.instance,
        "kind": np.array([codes[k] for k in f.kind], dtype=np.int8),
        "link": np.array([links.index(x) if x else -1 for x in f.link]),
        "link_names": links,
    }
    g = LabeledFrames.from_arrays(doc)
    np.testing.assert_array_equal(g.kind, f.kind)
    np.testing.assert_array_equal(g.link, f.link)
    with pytest.raises(DatasetError, match="expected a mapping of column name to array"):
        LabeledFrames.from_arrays(f)  # type: ignore[arg-type]
    with pytest.raises(DatasetError, match="field 'kind': missing field; need q, tau"):
        LabeledFrames.from_arrays({"q": f.q})
    with pytest.raises(DatasetError, match=r"kind codes must be 0\.\.2"):
        LabeledFrames.from_arrays({**doc, "kind": np.full(len(f), 7, dtype=np.int8)})
    with pytest.raises(DatasetError, match="p_base"):
        LabeledFrames.from_arrays({**doc, "p_base": f.p_base[:5]})
