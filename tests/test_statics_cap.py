"""The per-tendon tension cap (``max_tension_N``): the drive pays out above it.

Properties, not examples: the capped energy is C¹ with the exact gradient and Hessian
(finite differences), its Hessian is symmetric; a capped tendon holds exactly its cap
at a converged equilibrium (residuals at the solver's tolerance), which is the
uncapped equilibrium at the paid-out rest length; tension, pose and energy are
continuous across the cap; the compiled kernel equals the numpy reference; the
condensed stiffness is the finite-difference response to a small palm force; the
inverse kinematics, the limit finder and the virtual plant solve the capped model.
Without a cap (the default) nothing changes.
"""

from __future__ import annotations

import copy
import math
import warnings

import numpy as np
import pytest

from wristctl.config import Where
from wristctl.config.wrist import MAX_TENSION_N, WristConfig, parse_wrist_config
from wristctl.errors import ConfigError
from wristctl.statics import WristModel, backend
from wristctl.statics.energy import evaluate
from wristctl.statics.rotations import matrix_from_rotation_vector

MM = 1e-3
CAP_N = 10.0  # NTRT's default, 1000 units in a centimetre world


def _capped_config(base: WristConfig, cap: float | None, names=("q1", "q2", "q3", "q4")
                   ) -> WristConfig:
    doc = copy.deepcopy(dict(base.raw))
    for el in doc["elements"]:
        if el["name"] in names:
            el["max_tension_N"] = cap
    return parse_wrist_config(doc, Where("<test cap>"))


@pytest.fixture(scope="module")
def models() -> dict[str, WristModel]:
    """The default model, its capped twin (kernel), and the capped twin on numpy."""
    plain = WristModel.from_config()
    capped = WristModel.from_wrist_config(_capped_config(plain.config, CAP_N))
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(backend.ENV_VAR, "numpy")
        capped_np = WristModel.from_wrist_config(_capped_config(plain.config, CAP_N))
    return {"plain": plain, "capped": capped, "capped_np": capped_np}


def _drives(rng: np.random.Generator) -> np.ndarray:
    """Rest lengths that pull at least one tendon past 10 N (0 mm: the cone's extreme)."""
    rest = rng.uniform(20.0, 36.0, 4) * MM
    rest[rng.integers(4)] = rng.uniform(0.0, 6.0) * MM
    return rest


# -- configuration -------------------------------------------------------------


def test_the_default_has_no_cap_and_null_is_no_cap(models) -> None:
    plain = models["plain"]
    assert all(e.max_tension_N is None for e in plain.config.elements)
    assert np.all(np.isinf(plain.geometry.max_tension))
    cfg = _capped_config(plain.config, None)
    assert all(e.max_tension_N is None for e in cfg.elements)
    assert "max_tension_N" not in plain.equilibrium().to_json()["elements"][0]


@pytest.mark.parametrize(("bad", "words"), [(-1.0, "> 0"), (0.0, "> 0"), (5000.0, "1000"),
                                        ("ten", "expected a number")])
def test_a_bad_cap_is_refused_naming_the_key(models, bad, words) -> None:
    with pytest.raises(ConfigError) as exc:
        _capped_config(models["plain"].config, bad)
    assert "max_tension_N" in str(exc.value) and words in str(exc.value)


def test_a_cap_on_a_spring_is_refused(models) -> None:
    with pytest.raises(ConfigError, match="tendon's"):
        _capped_config(models["plain"].config, 10.0, names=("q5",))


def test_an_implausible_cap_is_read_with_a_warning(models) -> None:
    low = MAX_TENSION_N[0][0] / 2.0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        cfg = _capped_config(models["plain"].config, low)
    assert cfg.elements[0].max_tension_N == low
    assert any("max_tension_N" in str(w.message) for w in caught)


# -- energy, gradient, Hessian -------------------------------------------------


@pytest.mark.parametrize("seed", range(4))
def test_the_capped_energy_has_its_exact_gradient_and_hessian(models, seed) -> None:
    m = models["capped_np"]
    geom = m.geometry
    rng = np.random.default_rng(seed)
    eq = m.equilibrium(_drives(rng))
    positions = eq.positions + rng.uniform(-0.3, 0.3, (2, 3)) * MM
    rotations = matrix_from_rotation_vector(rng.uniform(-0.02, 0.02, (2, 3))) @ eq.rotations
    rest, g = eq.rest_length_all.copy(), eq.gravity
    force, torque = np.zeros(3), np.zeros(3)
    t = geom.tendons
    ev = evaluate(geom, positions, rotations, rest, g, force, torque)
    # The most stretched tendon at 1.5 times its cap, the others as they are.
    e = int(t[np.argmax(ev.stretch[t])])
    rest[e] = ev.lengths[e] - 1.5 * CAP_N / geom.stiffness[e]
    ev = evaluate(geom, positions, rotations, rest, g, force, torque)
    k_s = geom.stiffness[t] * ev.stretch[t]
    assert np.any(k_s > CAP_N), "the pose must hold a tendon above its cap"
    # No tendon within the finite-difference step of its kink (the Hessian jumps there).
    assert np.min(np.abs(k_s - CAP_N)) > 1e-3

    def state(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q = q.reshape(2, 6)
        return positions + q[:, :3], matrix_from_rotation_vector(q[:, 3:]) @ rotations

    def V(q: np.ndarray) -> float:
        return evaluate(geom, *state(q), rest, g, force, torque, gradient=False).energy

    def grad(q: np.ndarray) -> np.ndarray:
        return evaluate(geom, *state(q), rest, g, force, torque).gradient

    h = 1e-7
    basis = np.eye(12)
    g_fd = np.array([(V(h * e) - V(-h * e)) / (2 * h) for e in basis])
    assert np.linalg.norm(g_fd - ev.gradient) <= 1e-6 * np.linalg.norm(ev.gradient)
    # The gradient's derivative along a rotation increment is the Hessian's column
    # plus the exponential map's first-order term; at these small increments the
    # re-centred Hessian is checked by central differences of the gradient.
    h2 = 1e-6
    H_fd = np.array([(grad(h2 * e) - grad(-h2 * e)) / (2 * h2) for e in basis]).T
    H = ev.hessian
    assert np.abs(H - H.T).max() <= 1e-12 * np.abs(H).max()
    sym = 0.5 * (H_fd + H_fd.T)
    assert np.abs(sym - H).max() <= 1e-5 * np.abs(H).max()


def test_energy_and_tension_are_continuous_across_the_cap(models) -> None:
    m = models["capped_np"]
    geom = m.geometry
    eq = m.equilibrium()
    e = int(geom.tendons[0])
    k = geom.stiffness[e]
    L = eq.lengths[e]
    zero3 = np.zeros(3)
    values = []
    for ds in (-1e-9, 1e-9):
        rest = eq.rest_length_all.copy()
        rest[e] = L - CAP_N / k - ds  # stretch at the cap ± ds
        ev = evaluate(geom, eq.positions, eq.rotations, rest, eq.gravity, zero3, zero3)
        values.append((ev.energy, ev.tensions[e], ev.gradient))
    (e0, t0, g0), (e1, t1, g1) = values
    assert abs(t1 - t0) <= 2.0 * k * 1e-9
    assert abs(e1 - e0) <= 2.5 * CAP_N * 1e-9  # dV/dL0 = −T is continuous
    assert np.abs(g1 - g0).max() <= 2.0 * k * 1e-9  # force change; lever arms < 1 m


# -- equilibrium ---------------------------------------------------------------


@pytest.mark.parametrize("seed", range(6))
def test_a_capped_tendon_holds_its_cap_at_the_paid_out_rest_length(models, seed) -> None:
    m = models["capped"]
    rng = np.random.default_rng(10 + seed)
    rest = _drives(rng)
    eq = m.equilibrium(rest)
    assert eq.residual_force_N <= 1e-9 and eq.residual_moment_Nm <= 1e-10
    T = eq.tendon_tensions
    assert np.all(T <= CAP_N * (1 + 1e-12))
    assert np.any(eq.capped)
    np.testing.assert_allclose(T[eq.capped], CAP_N, rtol=1e-12)
    paid = eq.paid_out_rest_lengths
    assert np.all(paid[eq.capped] > rest[eq.capped])
    assert np.array_equal(paid[~eq.capped], rest[~eq.capped])
    # Equivalently: the uncapped mechanism at the paid-out rest lengths is the same
    # equilibrium (a capped tendon's rest length grew until its tension is the cap).
    same = models["plain"].equilibrium(paid, start=eq)
    assert np.abs(same.positions - eq.positions).max() <= 1e-9
    np.testing.assert_allclose(same.tendon_tensions, T, atol=1e-6)
    # Shortening a capped tendon further changes nothing (the drive pays out).
    shorter = rest.copy()
    shorter[eq.capped] = 0.5 * rest[eq.capped]
    again = m.equilibrium(shorter, start=eq)
    assert np.abs(again.positions - eq.positions).max() <= 1e-9
    np.testing.assert_allclose(again.paid_out_rest_lengths, paid, atol=1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_the_kernel_agrees_with_the_reference_on_capped_cases(models, seed) -> None:
    km, nm = models["capped"], models["capped_np"]
    rng = np.random.default_rng(30 + seed)
    rest = _drives(rng)
    d = rng.normal(size=3)
    gravity = 9.81 * d / np.linalg.norm(d)
    wrench = (np.concatenate([rng.uniform(-1, 1, 3), rng.uniform(-0.01, 0.01, 3)])
              if seed % 2 else np.zeros(6))
    k, n = km.equilibrium(rest, gravity, wrench), nm.equilibrium(rest, gravity, wrench)
    for a, b in ((k, n), (km.equilibrium(rest + 0.05 * MM, gravity, wrench, start=k),
                          nm.equilibrium(rest + 0.05 * MM, gravity, wrench, start=n))):
        assert np.abs(a.positions - b.positions).max() <= 1e-12
        assert np.abs(a.rotations - b.rotations).max() <= 1e-10
        assert a.iterations == b.iterations
        assert np.array_equal(a.capped, b.capped)
        assert a.stable == b.stable
        np.testing.assert_allclose(a.hessian, b.hessian, rtol=0,
                                   atol=1e-9 * np.abs(b.hessian).max())
    # The kernel's energy, gradient and Hessian at a capped pose equal the reference.
    ks = km.kernel
    assert isinstance(ks, backend.KernelSolver)
    from wristctl.statics import kernel

    zero3 = np.zeros(3)
    energy, grad, H = kernel.evaluate_with_hessian(
        ks.arrays, ks.palm, ks.kc, k.positions, k.rotations, k.rest_length_all, gravity,
        zero3, zero3)
    ref = evaluate(km.geometry, k.positions, k.rotations, k.rest_length_all, gravity, zero3,
                   zero3)
    assert energy == pytest.approx(ref.energy, rel=1e-13, abs=1e-15)
    # The gradient is a sum of forces of the order of the tensions (it is ~0 here).
    assert np.abs(grad - ref.gradient).max() <= 1e-12 * np.abs(ref.tensions).sum()
    assert np.abs(H - ref.hessian).max() <= 1e-12 * np.abs(ref.hessian).max()


def test_a_cap_above_every_tension_changes_nothing(models) -> None:
    plain = models["plain"]
    high = WristModel.from_wrist_config(_capped_config(plain.config, 900.0))
    rng = np.random.default_rng(5)
    for _ in range(4):
        rest = rng.uniform(8.0, 36.0, 4) * MM
        a, b = plain.equilibrium(rest), high.equilibrium(rest)
        assert not np.any(b.capped)
        assert np.abs(a.positions - b.positions).max() <= 1e-12
        assert a.iterations == b.iterations


def test_the_pose_is_continuous_as_a_tendon_reaches_its_cap(models) -> None:
    # Drive q1 down through the rest length where it reaches the cap: the tilt and the
    # tension move continuously (no jump at the kink), the tension saturates.
    m = models["capped"]
    rest = m.neutral_rest_lengths.copy()
    eq = m.equilibrium(rest)
    tilts, tensions = [], []
    for q1 in np.linspace(30.0, 0.0, 61) * MM:
        rest[0] = q1
        eq = m.equilibrium(rest, start=eq)
        tilts.append(np.hypot(*eq.palm_tilt_twist[0]))
        tensions.append(eq.tendon_tensions[0])
    tilts, tensions = np.array(tilts), np.array(tensions)
    assert tensions[0] < CAP_N and tensions[-1] == pytest.approx(CAP_N, rel=1e-12)
    assert np.all(np.diff(tensions) >= -1e-9)
    # 0.5 mm steps: with the cap the tilt changes by less per step than without.
    assert np.abs(np.diff(tilts)).max() <= 0.02  # rad per 0.5 mm
    both = (tensions[1:] >= CAP_N * (1 - 1e-12)) & (tensions[:-1] >= CAP_N * (1 - 1e-12))
    capped_steps = np.abs(np.diff(tilts))[both]
    assert capped_steps.size > 0 and capped_steps.max() <= 1e-9


# -- stiffness and sensitivities -----------------------------------------------


@pytest.mark.parametrize("seed", range(3))
def test_the_capped_stiffness_is_the_response_to_a_small_force(models, seed) -> None:
    m = models["capped"]
    rng = np.random.default_rng(50 + seed)
    rest = _drives(rng)
    eq = m.equilibrium(rest)
    assert np.any(eq.capped)
    C = np.linalg.inv(eq.palm_stiffness_matrix)[:3, :3]
    f = 1e-4  # N: moves the palm by ~0.1 µm, far from any tendon's kink
    for axis in range(3):
        w = np.zeros(6)
        w[axis] = f
        plus, minus = m.equilibrium(rest, wrench=w, start=eq), m.equilibrium(
            rest, wrench=-w, start=eq)
        assert np.array_equal(plus.capped, eq.capped)
        dx = (plus.palm_position - minus.palm_position) / (2 * f)
        assert np.abs(dx - C[:, axis]).max() <= 1e-4 * np.abs(C).max()


def test_a_capped_tendon_has_no_influence_and_the_others_their_own(models) -> None:
    m = models["capped"]
    rest = np.array([0.0, 30.0, 30.0, 30.0]) * MM
    eq = m.equilibrium(rest)
    assert eq.capped.tolist() == [True, False, False, False]
    S = eq.state_sensitivity
    assert np.abs(S[:, 0]).max() == 0.0
    np.testing.assert_allclose(eq.tendon_tension_sensitivity[0], 0.0, atol=0.0)
    # An uncapped column against a finite difference of the equilibrium.
    h = 1e-7
    up, down = rest.copy(), rest.copy()
    up[2] += h
    down[2] -= h
    p = 6 * m.geometry.palm
    dx = (m.equilibrium(up, start=eq).palm_position
          - m.equilibrium(down, start=eq).palm_position) / (2 * h)
    assert np.abs(dx - S[p:p + 3, 2]).max() <= 1e-5 * np.abs(S[p:p + 3, 2]).max()


def test_the_json_names_caps_only_on_a_capped_model(models) -> None:
    doc = models["capped"].equilibrium(np.array([0.0, 30.0, 30.0, 30.0]) * MM).to_json()
    q1 = doc["elements"][0]
    assert q1["max_tension_N"] == CAP_N and q1["capped"] is True
    assert q1["tension_N"] == pytest.approx(CAP_N, rel=1e-12)
    assert q1["paid_out_rest_length_m"] == pytest.approx(
        q1["length_m"] - CAP_N / q1["stiffness_N_per_m"], abs=1e-15)
    assert "max_tension_N" not in doc["elements"][4]  # a spring


# -- downstream: inverse kinematics, limits, the virtual plant ------------------


def test_the_inverse_kinematics_solves_the_capped_model(models) -> None:
    from wristctl.kinematics import InverseKinematics

    m = models["capped"]
    ik = InverseKinematics(m, progress=False)
    tilt = np.radians([12.0, -5.0])
    res = ik.solve(tilt, level=0.5)
    assert res.tilt_error_rad <= 1e-6
    eq = res.equilibrium
    assert np.all(eq.tendon_tensions <= CAP_N * (1 + 1e-12))
    rx, ry = eq.palm_tilt_twist[0]
    assert np.hypot(rx - tilt[0], ry - tilt[1]) <= 1e-6
    # The forward statics at the returned motors is the same state.
    rest = ik.actuation.rest_lengths_from_motors(res.motors)
    again = m.equilibrium(rest)
    assert np.abs(again.positions - eq.positions).max() <= 1e-9


def test_the_limit_finder_and_the_stiffness_range_know_the_cap(models) -> None:
    from wristctl.kinematics import InverseKinematics
    from wristctl.scenes import limit_finder

    plain = models["plain"]
    low = WristModel.from_wrist_config(_capped_config(plain.config, 5.0))
    # The screw tensions every tendon: at 5 N the caps take the stiffest states away.
    k_plain = InverseKinematics(plain, progress=False).stiffness_range(np.zeros(2))
    ik = InverseKinematics(low, progress=False)
    k_low = ik.stiffness_range(np.zeros(2))
    assert k_low.k_min_N_per_m == pytest.approx(k_plain.k_min_N_per_m, rel=1e-9)
    assert k_low.k_max_N_per_m < 0.5 * k_plain.k_max_N_per_m
    k = 250.0
    lim_low = limit_finder(low, iterations=8)(0.0, k)
    lim_plain = limit_finder(plain, iterations=8)(0.0, k)
    assert math.isfinite(lim_low) and 0.0 < lim_low < lim_plain
    res = ik.solve(np.array([0.98 * lim_low, 0.0]), k)
    assert res.tilt_error_rad <= 1e-6
    assert np.all(res.equilibrium.tendon_tensions <= 5.0 * (1 + 1e-12))
    # Above the range the capped model answers "unreachable", not a wrong tilt.
    assert math.isnan(limit_finder(low, iterations=8)(0.0, 1.1 * k_low.k_max_N_per_m))


def test_the_virtual_plant_pays_out_like_the_statics(models) -> None:
    from wristctl.sim.plant import WristPlant

    m = models["capped"]
    plant = WristPlant(m)
    amap = plant.actuation
    # M1 and the screw far enough to pull q3 (2 mm rest length) past the cap.
    joint = np.array([2.0, 0.0, 0.004])
    assert plant.update(joint, force=True)
    rest = amap.rest_lengths_from_motors(joint)
    eq = m.equilibrium(rest)
    assert np.any(eq.capped)
    np.testing.assert_allclose(plant.tendon_tensions, eq.tendon_tensions, atol=1e-9)
    np.testing.assert_allclose(plant.paid_out_rest_lengths, eq.paid_out_rest_lengths,
                               atol=1e-12)
    assert np.all(plant.tendon_tensions <= CAP_N * (1 + 1e-12))
    # The drives hold what the capped tendons pull: the efforts follow the capped tensions.
    expected = -(amap.matrix.T @ eq.tendon_tensions)
    np.testing.assert_allclose(plant.joint_efforts(), expected, rtol=1e-9,
                               atol=1e-9 * np.abs(expected).max())


def test_at_ntrts_cap_the_double_limit_is_above_the_single(models) -> None:
    # Issue 27's emulation of NTRT's 10 N actuator cap: single 31.94°, double 33.73°.
    from wristctl.paper import antagonistic_limits, deflection

    single, double = antagonistic_limits(models["capped"])
    a, b = (math.degrees(deflection(e.palm_quaternion)) for e in (single, double))
    assert a == pytest.approx(31.94, abs=0.02) and b == pytest.approx(33.73, abs=0.02)
    assert b > a
    assert single.capped.tolist() == [True, False, False, False]
    assert double.capped.tolist() == [True, True, False, False]
    # Uncapped, the order is reversed (the default model's known miss).
    s0, d0 = antagonistic_limits(models["plain"])
    assert deflection(d0.palm_quaternion) < deflection(s0.palm_quaternion)
