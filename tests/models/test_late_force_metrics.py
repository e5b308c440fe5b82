"""Issue 11's metrics: late frames (>= 0.2 s after the press started) and the force error."""

from __future__ import annotations

import numpy as np

from unitac.models.bundle import Prediction
from unitac.models.evaluate import late_contact, score
from unitac.models.frames import LabeledFrames


def _frames() -> LabeledFrames:
    # two episodes at 10 Hz: rest 0.0-0.1 s, then a press from 0.2 s to 0.9 s
    t = np.tile(np.arange(10) / 10.0, 2)
    contact = np.tile(np.arange(10) >= 2, 2)
    n = t.size
    p = np.where(contact[:, None], [0.1, 0.2, 0.3], np.nan)
    f = np.where(contact[:, None], [0.0, 0.0, -10.0], np.nan)
    return LabeledFrames(
        q=np.zeros((n, 2)), tau=np.zeros((n, 2)), contact=contact, p_base=p,
        marker=np.full(n, -1), configuration=np.zeros(n, dtype=np.int64),
        episode=np.repeat([0, 1], 10), instance=np.zeros(n, dtype=np.int64),
        kind=np.full(n, "marker"), t=t, link=np.full(n, "l"), region=np.full(n, "r"), f_base=f,
    )  # fmt: skip


def test_late_frames_and_force_error() -> None:
    fr = _frames()
    late = late_contact(fr)
    # press starts at 0.2 s: frames at 0.4 s and later are late
    np.testing.assert_array_equal(late[:10], np.arange(10) >= 4)
    np.testing.assert_array_equal(late[10:], late[:10])
    p = np.nan_to_num(fr.p_base) + np.where(late[:, None], 0.0, 0.05)  # 5 cm off when early
    det = late | ~fr.contact  # early frames missed, one false alarm per episode at rest
    det[[0, 10]] = True
    det[[1, 11]] = False
    force = np.nan_to_num(fr.f_base) * 1.2  # 20 % too large
    m = score(Prediction(p, det.astype(float), None, force), fr)
    assert m.l2_late_cm == 0.0 and m.l2_cm > 0.0
    assert m.recall_late == 100.0
    assert m.precision_late == 100.0 * 12 / 14  # 12 late hits, 2 false alarms
    assert abs(m.force_err_median - 20.0) < 1e-9 and m.force_frames == 16
    assert np.isnan(score(Prediction(p, det.astype(float)), fr).force_err_median)
