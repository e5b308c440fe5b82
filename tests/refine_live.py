"""The live == offline check that both refinements' tests make (FR3's fixed base and a
standing robot's floating base)."""

from __future__ import annotations

from typing import Any

import numpy as np


def check_live_equals_offline(b: Any, frames: Any, *, moved_share: float) -> None:
    """On configuration 1 of `frames`: `Bundle.predict` (refined) and `TouchSensor` (refined
    per contact frame) agree on every contact frame, and the refinement moved the point on more
    than `moved_share` of them against the same bundle without its ``refine`` section (so the
    check can fail)."""
    from unitac.models.bundle import Bundle
    from unitac.models.frames import rest_postures, rest_torques
    from unitac.runtime.estimator import TouchSensor
    from unitac.runtime.filters import NoFilter
    from unitac.types import JointFrame

    sel = np.nonzero(frames.configuration == 1)[0]
    sub = frames.subset(sel)
    tare, q_rest = rest_torques(frames)[sel], rest_postures(frames)[sel]
    kw = {"tare": tare, "t": sub.t, "episode": sub.episode, "q_rest": q_rest}
    pred = b.predict(sub.q, sub.tau, **kw)
    plain = Bundle(dict(b.config, refine=None), b.tensors).predict(sub.q, sub.tau, **kw)
    contact = pred.p_contact > 0.5
    moved = np.linalg.norm(pred.p_base - plain.p_base, axis=1) > 1e-6
    assert contact.sum() > 40 and moved[contact].mean() > moved_share
    sensor = TouchSensor.from_bundle(b, filter=NoFilter(), tare=tare[0], cache_tol=1e-12)
    sensor.set_tare(tare[0], q=q_rest[0])
    pts, forces = [], []
    for i in range(len(sub)):
        if i and sub.episode[i] != sub.episode[i - 1]:
            sensor.reset()
        est = sensor.update(
            JointFrame(10.0 * float(sub.episode[i]) + sub.t[i], sub.q[i], sub.tau[i])
        )
        assert est is not None and est.force is not None
        pts.append(est.p_contact)
        forces.append(est.force)
    assert pred.force is not None
    np.testing.assert_allclose(np.array(pts)[contact], pred.p_base[contact], atol=1e-5)
    # the live NNLS inverts each active set once per posture (`PreparedCones`); offline
    # eliminates per frame: ill-conditioned sets differ by ~1 mN
    np.testing.assert_allclose(np.array(forces)[contact], pred.force[contact], atol=1e-2)
