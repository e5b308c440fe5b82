"""TouchSensor behaviour: bad frames dropped and counted without touching the filter, the tare,
projection onto the robot's surface (link, region), the posture cache, and error messages."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from runtime_helpers import make_spec

from unitac.errors import BundleError, ConfigError
from unitac.runtime.estimator import TouchSensor
from unitac.runtime.filters import EmaWindow, NoFilter
from unitac.runtime.network import Head, NetworkSpec
from unitac.runtime.projection import SurfaceTable
from unitac.types import JointFrame

NAMES = [f"j{i}" for i in range(7)]


@pytest.mark.parametrize("backend", ["auto", "numpy"])
def test_bad_frames_are_dropped_counted_and_leave_the_filter_alone(backend: str) -> None:
    spec = make_spec(7, seed=1)
    rng = np.random.default_rng(1)
    good = [JointFrame(0.01 * i, rng.normal(size=7), rng.normal(size=7)) for i in range(30)]
    nan_q = rng.normal(size=7)
    nan_q[3] = np.nan
    inf_tau = rng.normal(size=7)
    inf_tau[0] = np.inf
    bad = [
        JointFrame(0.105, nan_q, rng.normal(size=7)),  # NaN in q
        JointFrame(0.106, rng.normal(size=7), inf_tau),  # inf in tau
        JointFrame(float("nan"), rng.normal(size=7), rng.normal(size=7)),  # NaN time
        JointFrame(0.107, rng.normal(size=6), rng.normal(size=7)),  # wrong length
        JointFrame(0.108, [0.0] * 7, rng.normal(size=7)),  # type: ignore[arg-type]  # not an array
        JointFrame(0.05, rng.normal(size=7), rng.normal(size=7)),  # time going backwards
        JointFrame(0.10, rng.normal(size=7), rng.normal(size=7)),  # same time as frame 10
    ]
    clean = TouchSensor(spec, joint_names=NAMES, filter=EmaWindow(), backend=backend)
    dirty = TouchSensor(spec, joint_names=NAMES, filter=EmaWindow(), backend=backend)
    for i, f in enumerate(good):
        a = clean.update(f)
        b = dirty.update(f)
        assert a is not None and b is not None
        assert np.array_equal(a.p_contact, b.p_contact) and a.in_contact == b.in_contact
        if i == 10:
            for bf in bad:
                assert dirty.update(bf) is None
                assert dirty.event is None
    st = dirty.stats
    assert (st.dropped_nonfinite, st.dropped_shape, st.dropped_time) == (3, 2, 2)
    assert st.dropped == 7
    assert st.frames == 37 and st.estimates == 30
    assert clean.stats.dropped == 0


def test_tare_is_captured_from_the_first_frames_at_rest() -> None:
    spec = make_spec(7, seed=2, features=("tau_minus_tare", "q"))
    rng = np.random.default_rng(2)
    rest = rng.normal(0.0, 5.0, 7)
    q0 = rng.normal(size=7)
    s = TouchSensor(spec, joint_names=NAMES, filter=NoFilter(), tare_s=0.1)
    assert s.tare is None
    i = 0
    while s.tare is None:
        assert s.update(JointFrame(0.01 * i, q0, rest + rng.normal(0.0, 0.01, 7))) is None
        i += 1
    t = 0.01 * i
    assert s.stats.taring == 11  # frames at t = 0.00 ... 0.10 s
    assert np.allclose(s.tare, rest, atol=0.02)
    # afterwards the estimate is the network of (tau - tare, q)
    tau = rest + rng.normal(0.0, 2.0, 7)
    est = s.update(JointFrame(t, q0, tau))
    assert est is not None
    expect = spec.forward_batch(q0[None], tau[None], tare=s.tare)["point"][0]
    assert np.allclose(est.p_contact, expect, atol=1e-5)
    with pytest.raises(
        ConfigError, match=r"tare must be \(7,\) finite rest torques \[Nm\], got shape \(3,\)"
    ):
        s.set_tare(np.zeros(3))


def _point_net(target: np.ndarray) -> NetworkSpec:
    """A network that outputs `target` (3,) [m] whatever the input, with contact prob ~1."""
    z = np.zeros((3, 14), np.float32)
    return NetworkSpec(
        n_joints=7,
        features=("tau", "q"),
        in_scale=np.ones(14),
        in_offset=np.zeros(14),
        trunk=(),
        heads=(
            Head("point", z, target.astype(np.float32)),
            Head("contact", z[:1].copy(), np.full(1, 8.0, np.float32)),
        ),
    )


def test_projection_finds_the_touched_link_and_follows_the_posture(fr3) -> None:  # type: ignore[no-untyped-def]
    pts = fr3.sample_surface(200, rng=np.random.default_rng(0))
    table = SurfaceTable.from_points(pts)
    k = 17
    q_home = fr3.home
    target = fr3.point_base(pts[k].link, pts[k].p_link, q_home)
    s = TouchSensor(
        _point_net(target),
        joint_names=fr3.joint_names,
        robot=fr3,
        surface=table,
        filter=NoFilter(),
        snap=True,
    )
    est = s.update(JointFrame(0.0, q_home, np.zeros(7)))
    assert est is not None
    assert est.link == pts[k].link and est.region == pts[k].region
    assert np.allclose(est.p_contact, target, atol=1e-9)
    assert s.stats.refreshes == 1
    # small joint noise stays within the cache tolerance: no new forward kinematics
    for i in range(1, 20):
        s.update(JointFrame(0.001 * i, q_home + 1e-4 * np.sin(i), np.zeros(7)))
    assert s.stats.refreshes == 1
    # a real posture change refreshes, and the table point moves with its link
    q2 = q_home.copy()
    q2[0] += 0.5
    est2 = s.update(JointFrame(1.0, q2, np.zeros(7)))
    assert est2 is not None and s.stats.refreshes == 2
    moved = fr3.point_base(pts[k].link, pts[k].p_link, q2)
    assert np.linalg.norm(moved - target) > 0.01
    assert s.last_surface_distance == pytest.approx(
        np.min(
            np.linalg.norm(
                np.array([fr3.point_base(p.link, p.p_link, q2) for p in pts]) - target, axis=1
            )
        ),
        abs=1e-9,
    )


def test_gravity_feature_is_linearised_exactly_enough(fr3) -> None:  # type: ignore[no-untyped-def]
    spec = make_spec(7, seed=5, features=("tau_minus_gravity", "q"))
    s = TouchSensor(spec, joint_names=fr3.joint_names, robot=fr3, filter=NoFilter(), cache_tol=0.02)
    rng = np.random.default_rng(5)
    q0 = fr3.home
    for i in range(5):
        q = q0 + (rng.uniform(-0.015, 0.015, 7) if i else 0.0)  # the cache is made at q0
        tau = rng.normal(0.0, 5.0, 7)
        est = s.update(JointFrame(0.01 * i, q, tau))
        assert est is not None
        # g(q) to first order about the cached posture: a second-order error, far below the
        # torque sensors' noise (FR3: 0.005 Nm RMS) at these distances
        g_lin = s._buf.grav.copy()
        assert np.max(np.abs(g_lin - fr3.gravity_torques(q))) < 0.01
        expect = spec.forward_batch(q[None], tau[None], gravity=g_lin[None])["point"][0]
        assert np.allclose(est.p_contact, expect, atol=1e-5)
    assert s.stats.refreshes == 1


def test_constructor_errors_name_the_problem(fr3) -> None:  # type: ignore[no-untyped-def]
    spec = make_spec(7, seed=0, hidden=(16,))
    with pytest.raises(ConfigError, match="6 joint names for a network of 7 joints"):
        TouchSensor(spec, joint_names=NAMES[:6])
    with pytest.raises(ConfigError, match="differ from the network's"):
        TouchSensor(spec, joint_names=NAMES, robot=fr3)
    with pytest.raises(ConfigError, match="needs the robot model"):
        TouchSensor(
            make_spec(7, features=("tau_minus_gravity", "q"), hidden=(16,)), joint_names=NAMES
        )
    with pytest.raises(ConfigError, match="cache_tol=0 must be > 0"):
        TouchSensor(spec, joint_names=NAMES, cache_tol=0)
    with pytest.raises(
        BundleError, match=r"unknown feature kind 'force'; valid kinds: \['q', 'tau'"
    ):
        make_spec(7, features=("force",))


def test_missing_bundle_says_what_a_bundle_is(tmp_path: Path) -> None:
    with pytest.raises(BundleError, match="not a bundle folder"):
        TouchSensor.from_bundle(tmp_path / "nope")


def test_c_and_numpy_projection_pick_the_same_point(fr3) -> None:  # type: ignore[no-untyped-def]
    """The kernel's 8-wide nearest-point search equals numpy's argmin, ties and padding too."""
    from unitac.runtime import _fastmlp

    if _fastmlp.load_library() is None:
        pytest.skip(f"no C kernel here: {_fastmlp.library_error()}")
    pts = fr3.sample_surface(203, rng=np.random.default_rng(3))  # not a multiple of 8
    pts = pts + pts[:5]  # exact duplicates: the first one must win
    table = SurfaceTable.from_points(pts)
    queries = np.random.default_rng(3).uniform(-0.8, 0.8, (300, 3))
    got = {}
    for backend in ("c", "numpy"):
        s = TouchSensor(
            _point_net(np.zeros(3)),
            joint_names=fr3.joint_names,
            robot=fr3,
            surface=table,
            backend=backend,
        )
        s.update(JointFrame(0.0, fr3.home, np.zeros(7)))  # builds the posture cache
        idx = []
        for p in queries:
            s._buf.out[:3] = p
            s._kernel.project()
            idx.append((int(s._buf.out[8]), float(s._buf.out[9])))
        got[backend] = idx
    assert [i for i, _ in got["c"]] == [i for i, _ in got["numpy"]]
    assert np.allclose([d for _, d in got["c"]], [d for _, d in got["numpy"]], rtol=0, atol=1e-12)
    assert max(i for i, _ in got["c"]) < 203  # a duplicate never beats its first copy


@pytest.mark.parametrize("backend", ["auto", "numpy"])
def test_a_new_posture_is_tared_again(backend: str) -> None:
    """retare_move: after a posture change the sensor takes the next tare_s seconds as the new
    rest torques (a recording's next configuration starts with its no-contact episode)."""
    spec = make_spec(7, seed=6, features=("tau_minus_tare", "q"))
    rng = np.random.default_rng(6)
    s = TouchSensor(
        spec, joint_names=NAMES, filter=NoFilter(), tare_s=0.05, retare_move=0.1, backend=backend
    )
    qa, qb = np.zeros(7), np.full(7, 0.3)
    rest_a, rest_b = rng.normal(0, 5, 7), rng.normal(0, 5, 7)
    out = []
    for i in range(200):
        q, rest = (qa, rest_a) if i < 100 else (qb, rest_b)
        q = q + rng.normal(0.0, 1e-4, 7)  # encoder noise stays below cache_tol
        out.append(s.update(JointFrame(0.01 * i, q, rest + rng.normal(0.0, 0.01, 7))))
    assert [e is None for e in out[:6]] == [True] * 6 and out[6] is not None
    assert [e is None for e in out[100:106]] == [True] * 6 and out[106] is not None
    assert all(e is not None for e in out[6:100]) and all(e is not None for e in out[106:])
    assert np.allclose(s.tare, rest_b, atol=0.02)
    assert s.stats.taring == 12
    with pytest.raises(ConfigError, match=r"retare_move=0.005 must exceed cache_tol=0.01 \[rad\]"):
        TouchSensor(spec, joint_names=NAMES, retare_move=0.005)


def test_estimates_are_real_contact_estimates() -> None:
    """The sensor builds estimates through slot descriptors: same type, fields, equality."""
    from unitac.runtime import estimator
    from unitac.types import ContactEstimate

    assert estimator._FAST_ESTIMATE
    s = TouchSensor(make_spec(7, seed=3, hidden=(16,)), joint_names=NAMES, filter=NoFilter())
    est = s.update(JointFrame(0.0, np.ones(7), np.ones(7)))
    assert type(est) is ContactEstimate
    assert est is not None
    same = ContactEstimate(est.t, est.p_contact, est.in_contact, est.link, est.region)
    assert repr(same) == repr(est)
    with pytest.raises(AttributeError):
        est.t = 1.0  # type: ignore[misc]  # still frozen
