"""The Numba kernels of the control tick equal independent NumPy formulations.

Oracles: the array formulas of the stance and swing leg laws (with
:func:`controllers.swing.swing_trajectory`), the NumPy build of the MPC's QP
(``build_qp(full=True)``), :meth:`Robot.pin_q_v` and :func:`quat_to_rot` for the
Pinocchio inputs, and NumPy products for the foot velocities and Jacobian blocks.
"""

from __future__ import annotations

import numpy as np
import pytest

from controllers.leg_kernel import leg_torques
from controllers.robots.kinematics_kernel import foot_terms, pin_q_v
from controllers.swing import swing_trajectory
from invopt.errors import ConfigError
from invopt.mpc_qp import build_qp
from invopt.rotations import quat_to_rot
from invopt.srb import world_inertia

GAINS = np.array([[1200.0, 1100.0, 250.0], [12.0, 11.0, 10.0], [9.0, 8.0, 7.0]])


def _rotation(rng):
    q = rng.normal(size=4)
    return quat_to_rot(q / np.linalg.norm(q))


def _leg_inputs(rng, stance):
    R = _rotation(rng)
    p, v, f, p0, pf = (rng.normal(size=(4, 3)) for _ in range(5))
    J = rng.normal(size=(4, 3, 3))
    phase = rng.uniform(-0.1, 1.1, 4)  # outside [0, 1] too: clipped
    g = rng.normal(size=18)
    leg_v = rng.permutation(np.arange(6, 18))
    tau_max = np.full(12, 30.0)  # some torques clip
    h = rng.uniform(0.04, 0.2, 4)  # per-leg apex heights
    lift = rng.choice([0.0, 0.3], 4)  # per-leg lift fractions
    inertia = (rng.normal(size=(4, 3, 3)) if rng.integers(2) else np.zeros((0, 3, 3)))
    return (R, p, v, J, f, np.array(stance), phase, p0, pf, 0.13, h, lift, GAINS, g, leg_v,
            tau_max, inertia, np.zeros((4, 3)))


def _acceleration(p0, pf, phase, T, h, lift, eps=1e-6):
    """Second derivative in time of swing_trajectory by central differences of its velocity."""
    dphi = eps / T
    v1 = swing_trajectory(p0, pf, phase + dphi, T, h, lift)[1]
    v0 = swing_trajectory(p0, pf, phase - dphi, T, h, lift)[1]
    return (v1 - v0) / (2 * eps)


def _leg_torques_numpy(R, p, v, J, f, stance, phase, p0, pf, T, h, lift, gains, g, leg_v,
                       tau_max, inertia, f_out):
    kp, kd, kd_st = gains
    p_d, v_d = swing_trajectory(p0, pf, phase, T, h, lift)
    body = lambda x: x @ R  # noqa: E731  (rows R^T x)
    w = kp * body(p_d - p) + kd * body(v_d - v)
    if len(inertia):
        w = w + np.einsum("iab,ib->ia", inertia, body(_acceleration(p0, pf, phase, T, h, lift)))
    swing = w @ R.T
    stand = (-kd_st * body(v)) @ R.T - f
    force = np.where(stance[:, None], stand, swing)
    f_out[:] = force
    tau = np.einsum("irj,ir->ij", J, force).reshape(-1) + g[leg_v]
    return np.clip(tau, -tau_max, tau_max), np.where(stance[:, None], f, 0.0)


@pytest.mark.parametrize("pattern", range(16))
def test_leg_kernel_equals_the_array_formulas(pattern):
    """Every stance pattern; in each case half the joints (drawn at random) get a torque
    limit at half their unclipped torque, so the kernel must clip them to exactly
    +-tau_max with the torque's sign, and the other half a limit above it."""
    rng = np.random.default_rng(pattern)
    stance = [bool(pattern >> i & 1) for i in range(4)]
    for _ in range(5):
        args = _leg_inputs(rng, stance)
        i_tau = 15  # tau_max's place in the kernel's arguments
        free, _ = _leg_torques_numpy(*args[:i_tau], np.full(12, np.inf), *args[i_tau + 1 :])
        clip = rng.permutation(12) < 6
        tau_max = np.where(clip, 0.5 * np.abs(free), 2.0 * np.abs(free) + 1.0)
        args = (*args[:i_tau], tau_max, *args[i_tau + 1 :])
        tau, grf = leg_torques(*args)
        force = args[-1].copy()
        tau_ref, grf_ref = _leg_torques_numpy(*args)
        np.testing.assert_allclose(force, args[-1], rtol=1e-6, atol=1e-4)  # the feet's forces
        # the feedforward's acceleration by finite differences: 1e-6 relative
        tol = 1e-6 if len(args[-2]) else 1e-12
        np.testing.assert_allclose(tau, tau_ref, rtol=tol, atol=tol * 100)
        np.testing.assert_array_equal(grf, grf_ref)
        # clipping exercised: half the joints limited at half their torque, exactly there
        np.testing.assert_array_equal(tau[clip], np.sign(free[clip]) * tau_max[clip])
        np.testing.assert_allclose(tau[~clip], free[~clip], rtol=tol, atol=tol * 100)


def test_leg_kernel_passes_nan_through_the_clip():
    rng = np.random.default_rng(0)
    args = list(_leg_inputs(rng, [True, False, True, True]))
    args[1] = args[1].copy()
    args[1][1, 0] = np.nan  # the swing foot's position
    tau, _ = leg_torques(*args)
    assert np.isnan(tau[3:6]).all() and np.isfinite(np.delete(tau, [3, 4, 5])).all()


def test_stack_refuses_a_swing_leg_without_swing_time(go2):
    from controllers.stack import LocomotionController

    c = LocomotionController(go2)
    s = go2.standing_state()
    kin = go2.kinematics(s)
    contact = np.array([True, False, True, True])
    with pytest.raises(ConfigError, match="swing duration must be positive"):
        c._leg_torques(s, kin.base_rot, kin, contact, contact.tolist(), [0.0, 0.5, 0.0, 0.0],
                       0.0, 0.13, np.zeros(3), 0.0)


def _qp_args(rng, contacts):
    N, yaw = contacts.shape[0], rng.uniform(-3.0, 3.0)
    x0 = rng.normal(size=13)
    x0[12] = -9.81
    inertia_w = world_inertia(np.diag([0.11, 0.35, 0.38]), yaw)
    return (x0, rng.normal(size=(N, 12)), contacts, 16.0, inertia_w,
            rng.normal(scale=0.2, size=(4, 3)), yaw, 0.026, rng.uniform(0.1, 50.0, 12),
            1e-5, 0.4, 200.0)


def _assert_same_qp(a, b, rng):
    assert b.A_qp is None and b.B_qp is None
    np.testing.assert_array_equal(a.columns, b.columns)
    u = rng.normal(size=a.n)
    for x, y in ((a.H, b.H), (a.g, b.g), (a._free, b._free), (a._B_c, b._B_c),
                 (a.predict(u), b.predict(u))):
        scale = max(np.max(np.abs(x), initial=0.0), 1e-300)
        np.testing.assert_allclose(y, x, rtol=0, atol=1e-13 * scale)
    assert b.c == pytest.approx(a.c, rel=1e-13)
    assert b.objective(u) == pytest.approx(a.objective(u), rel=1e-12)


def test_compiled_qp_equals_the_numpy_build_on_50_problems():
    rng = np.random.default_rng(7)
    for _ in range(50):
        args = _qp_args(rng, rng.random((10, 4)) < 0.6)
        _assert_same_qp(build_qp(*args), build_qp(*args, full=False), rng)


@pytest.mark.parametrize("stance", [True, False])
def test_compiled_qp_with_all_or_no_feet_in_stance(stance):
    rng = np.random.default_rng(int(stance))
    args = _qp_args(rng, np.full((10, 4), stance))
    a, b = build_qp(*args), build_qp(*args, full=False)
    assert b.n == (120 if stance else 0)
    _assert_same_qp(a, b, rng)


def test_pinocchio_inputs_equal_pin_q_v(go2):
    rng = np.random.default_rng(3)
    kin = go2._kin
    for _ in range(20):
        s = go2.standing_state()
        quat = rng.normal(size=4)
        s.base_quat = quat / np.linalg.norm(quat)
        s.base_lin_vel, s.base_ang_vel = rng.normal(size=3), rng.normal(size=3)
        s.q, s.dq = go2.nominal_q + 0.2 * rng.normal(size=12), rng.normal(size=12)
        buf = np.concatenate((s.base_pos, s.base_quat, s.base_lin_vel, s.base_ang_vel,
                              s.q, s.dq))
        q, v, R = pin_q_v(buf, kin._q_src, kin._v_src)
        q_ref, v_ref = go2.pin_q_v(s)
        np.testing.assert_array_equal(q, q_ref)
        np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-14)
        np.testing.assert_array_equal(R, quat_to_rot(s.base_quat))


def test_foot_terms_equal_numpy_products():
    rng = np.random.default_rng(4)
    J6, v = rng.normal(size=(4, 6, 18)), rng.normal(size=18)
    leg_v = rng.permutation(np.arange(6, 18))
    vel, J_leg = foot_terms(J6, v, leg_v)
    np.testing.assert_allclose(vel, J6[:, :3] @ v, rtol=1e-13, atol=1e-13)
    np.testing.assert_array_equal(J_leg, np.stack(
        [J6[i, :3][:, leg_v[3 * i : 3 * i + 3]] for i in range(4)]))


def test_kernels_compile_without_a_writable_cache(tmp_path):
    """Where Numba finds no cache directory it refuses cache=True ("cannot cache
    function"); the kernels then compile uncached, with a warning naming NUMBA_CACHE_DIR."""
    import os
    import subprocess
    import sys

    code = (
        "import warnings, numpy as np\n"
        "from numba.core import caching\n"
        "caching.CacheImpl._locator_classes = []  # no cache directory anywhere\n"
        "with warnings.catch_warnings(record=True) as seen:\n"
        "    warnings.simplefilter('always')\n"
        "    from controllers.leg_kernel import _clip01\n"
        "print(_clip01(2.0), _clip01(-1.0), _clip01(0.25))\n"
        "print(sorted({str(w.message).split(' (')[0] for w in seen}))\n"
        "print(all('NUMBA_CACHE_DIR' in str(w.message) for w in seen), len(seen))\n"
    )
    blocked = tmp_path / "a_file"  # a cache directory below a file cannot be created
    blocked.write_text("")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(blocked / "cache")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=tmp_path, env=env).stdout.splitlines()
    assert out[0] == "1.0 0.0 0.25"
    assert out[1] == ("['Numba cannot cache controllers.leg_kernel._clip01', "
                      "'Numba cannot cache controllers.leg_kernel.leg_torques']")
    assert out[2] == "True 2"
    from invopt.jit import compiled

    with pytest.raises(TypeError):  # other errors are not swallowed
        compiled(42)


def test_mpc_kernel_compiles_in_the_background_on_a_first_run(tmp_path):
    """A first run (empty cache): the MPC's QP kernel compiles in a background process
    while the stack compiles its leg and kinematics kernels; the stack then loads it from
    the cache (one cache hit, no compilation in the process), and its plan equals that of a
    process that compiled the kernel itself. With the cache filled nothing is started."""
    import os
    import subprocess
    import sys

    code = (
        "import numpy as np\n"
        "import controllers.convex_mpc as cm\n"
        "from controllers.robots import load_robot\n"
        "from controllers.stack import LocomotionController\n"
        "from invopt.mpc_qp_kernel import stance_qp\n"
        "from invopt.jit import is_cached\n"
        "print(is_cached(stance_qp), cm.prefetch_kernels(), cm.prefetch_kernels())\n"
        "c = LocomotionController(load_robot('go2'))\n"
        "print(sum(stance_qp.stats.cache_hits.values()),"
        " sum(stance_qp.stats.cache_misses.values()), cm.prefetch_kernels())\n"
        "x0 = np.r_[np.zeros(5), 0.3, np.zeros(6), -9.81]\n"
        "r = np.array([[0.2, -0.15, -0.3], [0.2, 0.15, -0.3], [-0.2, -0.15, -0.3],"
        " [-0.2, 0.15, -0.3]])\n"
        "N = c.mpc.config.horizon\n"
        "ref = np.tile(x0[:12], (N, 1))\n"
        "print(repr(c.mpc.solve(x0, ref, np.ones((N, 4), bool), r, 0.0).forces.sum()))\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}

    def run(cache: str, prefetch: bool) -> list[str]:
        env["XDG_CACHE_HOME"] = str(tmp_path / cache)
        src = code if prefetch else code.replace("cm.prefetch_kernels(), cm.prefetch_kernels()",
                                                 "False, False").replace(
            "from controllers.stack", "cm.prefetch_kernels = lambda: False\nfrom controllers.stack")
        return subprocess.run([sys.executable, "-c", src], capture_output=True, text=True,
                              check=True, cwd=tmp_path, env=env, timeout=600).stdout.splitlines()

    first = run("cache", prefetch=True)
    assert first[:2] == ["False True False", "1 0 False"]  # started once; loaded, not compiled
    again = run("cache", prefetch=True)
    assert again[:2] == ["True False False", "1 0 False"]  # cached: nothing started
    alone = run("other", prefetch=False)  # compiled in the process itself
    assert alone[:2] == ["False False False", "0 1 False"]
    assert first[2] == again[2] == alone[2]


def test_missing_on_disk_is_sure_only_without_an_index(tmp_path, monkeypatch):
    """The check before importing Numba: True only for a writable cache directory with no
    index file of the kernel; an index file, or NUMBA_CACHE_DIR, makes it False."""
    import sys

    from invopt.jit import cache_dir, missing_on_disk

    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert missing_on_disk("invopt.mpc_qp_kernel", "stance_qp")
    tag = f"py{sys.version_info.major}{sys.version_info.minor}"
    index = cache_dir() / "invopt.mpc_qp_kernel" / f"mpc_qp_kernel.stance_qp-30.{tag}.nbi"
    index.write_bytes(b"")
    assert not missing_on_disk("invopt.mpc_qp_kernel", "stance_qp")
    assert missing_on_disk("invopt.mpc_qp_kernel", "other_kernel")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba"))
    assert not missing_on_disk("invopt.mpc_qp_kernel", "other_kernel")
