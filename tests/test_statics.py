"""Statics: equilibrium, exact derivatives, symmetry, stiffness, warm starts, trends."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wristctl.cli import main as cli_main
from wristctl.errors import EquilibriumError
from wristctl.statics import WristModel
from wristctl.statics.energy import evaluate
from wristctl.statics.rotations import matrix_from_rotation_vector
from wristctl.statics.solver import SolverOptions

MM = 1e-3


@pytest.fixture(scope="module")
def model() -> WristModel:
    return WristModel.from_config()


def independent_residuals(doc: dict) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Net force and moment on each free body, rebuilt from the JSON alone.

    Uses only element endpoints and tensions, contact points, normals and forces,
    masses, centres of mass, gravity and the wrench — none of the solver's gradient
    code.  A contact pushes its point body along the normal and the plane body back,
    both at the contact point.
    """
    g = np.array(doc["gravity_m_s2"])
    out = {}
    for body in ("carpal", "palm"):
        origin = np.array(doc[body]["position_m"])
        f = doc["bodies"][body]["mass_kg"] * g
        m = np.cross(np.array(doc["bodies"][body]["com_world_m"]) - origin, f)
        for el in doc["elements"]:
            a, b = (np.array(p) for p in el["endpoints_world_m"])
            u = (b - a) / np.linalg.norm(b - a)
            for end, point, direction in ((0, a, u), (1, b, -u)):
                if el["bodies"][end] == body:
                    force = el["tension_N"] * direction  # a cable pulls its end inward
                    f = f + force
                    m = m + np.cross(point - origin, force)
        for c in (doc.get("contacts") or {}).get("points", []):
            for name, sign in ((c["point_body"], 1.0), (c["plane_body"], -1.0)):
                if name == body:
                    force = sign * c["force_N"] * np.array(c["normal_world"])
                    f = f + force
                    m = m + np.cross(np.array(c["point_world_m"]) - origin, force)
        if body == "palm":
            f = f + np.array(doc["wrench"]["force_N"])
            m = m + np.array(doc["wrench"]["torque_Nm"])
        out[body] = (f, m)
    return out


def test_neutral_equilibrium_residual_is_below_tolerance(model) -> None:
    doc = model.equilibrium().to_json()
    assert doc["converged"] and doc["stable"]
    assert doc["residual_force_N"] <= 1e-9
    assert doc["residual_moment_Nm"] <= 1e-10
    for body, (f, m) in independent_residuals(doc).items():
        assert np.max(np.abs(f)) < 1e-9, body
        assert np.max(np.abs(m)) < 1e-10, body


@settings(max_examples=25, deadline=None, derandomize=True)
@given(
    rest_mm=st.lists(st.floats(8.0, 36.0), min_size=4, max_size=4),
    gravity_dir=st.tuples(*[st.floats(-1.0, 1.0)] * 3),
    g_scale=st.sampled_from([0.0, 9.81]),
    force=st.tuples(*[st.floats(-1.0, 1.0)] * 3),
    torque=st.tuples(*[st.floats(-0.01, 0.01)] * 3),
)
def test_any_valid_input_reaches_a_force_balance(model, rest_mm, gravity_dir, g_scale,
                                                 force, torque) -> None:
    # Valid input: rest lengths within the paper's working range [8, 36] mm, gravity of
    # any direction (or none), a palm load up to 1 N and 0.01 N*m.
    d = np.array(gravity_dir)
    g = np.zeros(3) if np.linalg.norm(d) < 1e-3 else g_scale * d / np.linalg.norm(d)
    res = model.equilibrium(np.array(rest_mm) * MM, gravity=g, wrench=[*force, *torque])
    doc = res.to_json()
    for body, (f, m) in independent_residuals(doc).items():
        assert np.max(np.abs(f)) < 1e-9, body
        assert np.max(np.abs(m)) < 1e-10, body
    assert all(el["tension_N"] >= 0.0 for el in doc["elements"])
    assert all(el["slack"] == (el["tension_N"] == 0.0) for el in doc["elements"])


def _perturbed_energy(model, positions, rotations, rest, gravity, force, q):
    q = q.reshape(-1, 6)
    r = positions + q[:, :3]
    R = matrix_from_rotation_vector(q[:, 3:]) @ rotations
    # The energy of a constant torque along the straight path is -τ·φ_palm.
    return evaluate(model.geometry, r, R, rest, gravity, force[:3], force[3:],
                    gradient=False).energy - force[3:] @ q[model.geometry.palm, 3:]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gradient_and_hessian_match_finite_differences(model, seed) -> None:
    rng = np.random.default_rng(seed)
    eq = model.equilibrium(model.neutral_rest_lengths + rng.uniform(-3, 3, 4) * MM)
    # Move away from equilibrium so the gradient is not zero and the rotational
    # second-order terms matter.
    positions = eq.positions + rng.uniform(-1, 1, (2, 3)) * MM
    rotations = matrix_from_rotation_vector(rng.uniform(-0.05, 0.05, (2, 3))) @ eq.rotations
    rest = eq.rest_length_all
    gravity = rng.normal(size=3) * 5.0
    wrench = np.concatenate([rng.normal(size=3), rng.normal(size=3) * 0.01])
    ev = evaluate(model.geometry, positions, rotations, rest, gravity, wrench[:3], wrench[3:])
    assert not np.any(np.abs(ev.stretch) < 1e-5), "test state must be away from slack kinks"
    _assert_derivatives_match(model, positions, rotations, rest, gravity, wrench, ev,
                              h1=1e-6, h=1e-5, rtol=1e-6)


def _assert_derivatives_match(model, positions, rotations, rest, gravity, wrench, ev, *,
                              h1: float, h: float, rtol: float) -> None:
    """Exact gradient and Hessian of ``ev`` against central differences of the energy."""
    n = 12
    V = lambda q: _perturbed_energy(model, positions, rotations, rest, gravity, wrench, q)  # noqa: E731
    g_fd = np.array([(V(h1 * e) - V(-h1 * e)) / (2 * h1) for e in np.eye(n)])
    assert np.linalg.norm(g_fd - ev.gradient) <= rtol * np.linalg.norm(ev.gradient)
    H_fd = np.empty((n, n))
    for i, ei in enumerate(np.eye(n)):
        for j, ej in enumerate(np.eye(n)):
            H_fd[i, j] = (V(h * (ei + ej)) - V(h * (ei - ej)) - V(h * (ej - ei))
                          + V(-h * (ei + ej))) / (4 * h * h)
    H = ev.hessian
    assert np.allclose(H, H.T, rtol=0, atol=1e-9 * np.abs(H).max())
    # Relative error per block (translation/rotation entries differ by ~1e4 in scale).
    for rows in (slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)):
        for cols in (slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)):
            block, block_fd = H[rows, cols], H_fd[rows, cols]
            scale = max(np.abs(block).max(), 1e-3 * np.abs(H).max())
            assert np.abs(block - block_fd).max() <= rtol * scale


def test_the_rotational_second_order_term_is_needed(model) -> None:
    # Without ½(F aᵀ + a Fᵀ) − (F·a) I the Hessian would not match: check that this
    # term is of a size the finite-difference test above would catch.
    eq = model.neutral
    ev = evaluate(model.geometry, eq.positions, eq.rotations, eq.rest_length_all,
                  model.default_gravity, np.zeros(3), np.zeros(3))
    M = ev._M[1]  # palm
    rot = 0.5 * (M + M.T) - np.trace(M) * np.eye(3)
    assert np.abs(rot).max() > 1e-3 * np.abs(ev.hessian[9:, 9:]).max()


def test_equal_rest_lengths_give_no_tilt_and_isotropic_radial_stiffness(model) -> None:
    for q in (10.0, 20.0, 30.0, 35.0):
        res = model.equilibrium([q * MM] * 4)
        tilt, twist = res.palm_tilt_twist
        assert np.max(np.abs(tilt)) < 1e-9 and abs(twist) < 1e-9
        assert np.max(np.abs(res.palm_position[:2])) < 1e-12
        s = res.to_json()["stiffness"]
        assert s["radial_x_N_per_m"] == pytest.approx(s["radial_y_N_per_m"], rel=1e-9)
        assert s["radial_x_N_per_m"] == pytest.approx(s["radial_diag_N_per_m"], rel=1e-9)


@pytest.mark.parametrize("seed", range(4))
def test_mirrored_inputs_give_mirrored_poses(model, seed) -> None:
    rng = np.random.default_rng(seed)
    u = model.neutral_rest_lengths + rng.uniform(-4, 4, 4) * MM
    base = model.equilibrium(u)
    p, (tilt, twist) = base.palm_position, base.palm_tilt_twist
    # Mirror x -> -x swaps N2 (-x) and N4 (+x): q2 <-> q4.  A rotation vector is axial,
    # so under that reflection (rx, ry, rz) -> (rx, -ry, -rz).
    mx = model.equilibrium(u[[0, 3, 2, 1]])
    assert np.allclose(mx.palm_position, p * [-1, 1, 1], atol=1e-12)
    mt, mtw = mx.palm_tilt_twist
    assert np.allclose(mt, tilt * [1, -1], atol=1e-10) and mtw == pytest.approx(-twist, abs=1e-10)
    # Mirror y -> -y swaps q1 (+y) and q3 (-y): (rx, ry, rz) -> (-rx, ry, -rz).
    my = model.equilibrium(u[[2, 1, 0, 3]])
    assert np.allclose(my.palm_position, p * [1, -1, 1], atol=1e-12)
    mt, mtw = my.palm_tilt_twist
    assert np.allclose(mt, tilt * [-1, 1], atol=1e-10) and mtw == pytest.approx(-twist, abs=1e-10)
    assert np.allclose(np.sort(my.tensions), np.sort(base.tensions), atol=1e-9)


@pytest.mark.parametrize("q_mm", [12.0, 30.0])
@pytest.mark.parametrize("direction", [(1, 0, 0), (0, 1, 0), (1, 1, 0), (0, 0, 1)])
def test_condensed_stiffness_matches_small_load_finite_differences(model, q_mm, direction):
    # The paper's method: load the palm centre, divide force by displacement along it.
    u = [q_mm * MM] * 4
    res = model.equilibrium(u)
    n = np.array(direction, float) / np.linalg.norm(direction)
    k = res.directional_stiffness(n)
    load = 1e-7 * k  # moves the palm about 0.1 µm: linear, yet far above rounding
    plus = model.equilibrium(u, wrench=[*(load * n), 0, 0, 0], start=res)
    minus = model.equilibrium(u, wrench=[*(-load * n), 0, 0, 0], start=res)
    slope = 2 * load / float(n @ (plus.palm_position - minus.palm_position))
    assert slope == pytest.approx(k, rel=1e-2)
    named = {(1, 0, 0): "radial_x_N_per_m", (0, 1, 0): "radial_y_N_per_m",
             (1, 1, 0): "radial_diag_N_per_m", (0, 0, 1): "axial_N_per_m"}[direction]
    assert res.to_json()["stiffness"][named] == pytest.approx(k, rel=1e-12)


def test_warm_start_equals_cold_start(model) -> None:
    targets = [np.array(t) * MM for t in ([30, 30, 30, 30], [26, 31, 34, 29], [12, 14, 12, 10],
                                          [33, 24, 27, 36], [9, 9, 9, 9])]
    previous = model.neutral
    for u in targets:
        cold = model.equilibrium(u)
        warm = model.equilibrium(u, start=previous)
        assert np.allclose(warm.positions, cold.positions, atol=1e-12)
        assert np.allclose(warm.rotations, cold.rotations, atol=1e-10)
        assert np.allclose(warm.tensions, cold.tensions, atol=1e-8)
        previous = warm


def test_warm_start_from_a_nearby_state_takes_few_iterations(model) -> None:
    res = model.neutral
    for i in range(20):
        u = model.neutral_rest_lengths + np.array([1, -1, 0.5, -0.5]) * 5e-5 * math.sin(i)
        res = model.equilibrium(u, start=res)
        assert res.iterations <= 3


def test_shortening_all_tendons_raises_radial_stiffness_several_times(model) -> None:
    qs = np.linspace(35, 10, 11)
    radial = [model.equilibrium([q * MM] * 4).radial_stiffness for q in qs]
    assert np.all(np.diff(radial) > 0), radial
    assert radial[-1] / radial[0] > 5.0
    # Sanity anchor: a few hundred N/m at 30 mm (the paper's radial stiffness, read as N/cm).
    assert 100.0 < model.equilibrium([30 * MM] * 4).radial_stiffness < 1000.0


@pytest.mark.parametrize(("pair", "axis"), [((0, 2), 0), ((1, 3), 1)])
def test_differential_pair_tilts_about_its_axis_without_twist(model, pair, axis) -> None:
    u = model.neutral_rest_lengths.copy()
    u[pair[0]] -= 4 * MM
    u[pair[1]] += 4 * MM
    tilt, twist = model.equilibrium(u).palm_tilt_twist
    assert abs(math.degrees(tilt[axis])) > 3.0
    assert abs(tilt[1 - axis]) < 1e-9
    assert abs(math.degrees(twist)) < 0.1
    # Shortening q1 (+y) lowers the palm's +y edge: negative rotation about x; shortening
    # q2 (-x) lowers its -x edge: negative rotation about y (README Conventions).
    assert tilt[axis] < 0


def test_horizontal_mount_sags_along_gravity(model) -> None:
    res = model.equilibrium(gravity=[0.0, -9.81, 0.0])
    assert res.palm_position[1] < -1e-3  # millimetres of sag, as on the prototype
    stiffer = model.equilibrium([15 * MM] * 4, gravity=[0.0, -9.81, 0.0])
    assert stiffer.palm_position[1] > res.palm_position[1]  # sag falls as stiffness rises


def test_non_convergence_raises_with_residual_and_inputs(model) -> None:
    strict = WristModel(model.config)
    strict.options = SolverOptions(max_iterations=1)
    with pytest.raises(EquilibriumError, match=r"residual force .* N.*rest lengths"):
        strict.equilibrium([10 * MM] * 4)


@pytest.mark.parametrize(
    ("kwargs", "phrase"),
    [
        ({"rest_lengths": [0.03] * 3}, "shape (4,)"),
        ({"rest_lengths": [0.03, 0.03, float("nan"), 0.03]}, "finite"),
        ({"rest_lengths": [0.03, 0.03, -0.01, 0.03]}, ">= 0"),
        ({"gravity": [0, 0]}, "gravity must have shape (3,)"),
        ({"wrench": [0, 0, 1]}, "wrench must have shape (6,)"),
    ],
)
def test_bad_arguments_raise_value_error(model, kwargs, phrase) -> None:
    with pytest.raises(ValueError, match=phrase.replace("(", r"\(").replace(")", r"\)")):
        model.equilibrium(**kwargs)


def test_cli_json_is_the_result_json(model, capsys) -> None:
    assert cli_main(["statics", "--tendons", "28", "31", "32", "29", "--gravity", "0", "-9.81",
                     "0", "--wrench", "0.1", "0", "0", "0", "0", "0.001", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    expected = model.equilibrium(np.array([28, 31, 32, 29]) * MM, gravity=[0, -9.81, 0],
                                 wrench=[0.1, 0, 0, 0, 0, 0.001]).to_json()
    assert doc == json.loads(json.dumps(expected))
    assert set(doc) == {
        "converged", "iterations", "residual_force_N", "residual_moment_Nm",
        "min_hessian_eigenvalue", "stable", "palm", "carpal", "bodies", "gravity_m_s2",
        "wrench", "elements", "contacts", "stiffness",
    }
    assert set(doc["bodies"]) == {"forearm", "carpal", "palm"}
    assert set(doc["elements"][0]) == {
        "name", "kind", "bodies", "endpoints_world_m", "length_m", "rest_length_m",
        "stiffness_N_per_m", "tension_N", "slack",
    }
    assert set(doc["stiffness"]) == {"matrix_6x6", "axial_N_per_m", "radial_x_N_per_m",
                                     "radial_y_N_per_m", "radial_diag_N_per_m"}


def test_cli_motor_positions_match_the_actuation_map(model, capsys) -> None:
    assert cli_main(["statics", "--m1-deg", "20", "--m3-mm", "1.5", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    rest = {el["name"]: el["rest_length_m"] for el in doc["elements"]}
    r = 0.010 * math.radians(20)
    assert rest["q3"] == pytest.approx(0.030 - r - 2 * 0.0015)
    assert rest["q1"] == pytest.approx(0.030 + r - 2 * 0.0015)
    assert rest["q2"] == pytest.approx(0.030 - 2 * 0.0015)
    assert doc["palm"]["quaternion_wxyz"][1] > 0  # positive M1 tilts about +x


@pytest.mark.parametrize(
    "argv",
    [
        ["statics", "--tendons", "30", "30", "30"],
        ["statics", "--tendons", "30", "nan", "30", "30"],
        ["statics", "--tendons", "30", "-2", "30", "30"],
        ["statics", "--gravity", "0", "0"],
        ["statics", "--wrench", "1", "2", "3"],
        ["statics", "--m1-deg", "inf"],
        ["statics", "--m1-deg", "10", "--tendons", "30", "30", "30", "30"],
    ],
)
def test_cli_bad_arguments_give_one_line_and_exit_2(argv, capsys) -> None:
    try:
        code = cli_main(argv)
    except SystemExit as exc:  # argparse exits on its own for malformed arguments
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "error" in err


def test_cli_table_output(capsys) -> None:
    assert cli_main(["statics"]) == 0
    out = capsys.readouterr().out
    assert "converged in" in out and "stable" in out and "q20" in out
    assert "palm stiffness" in out


def test_tendon_sensitivities_match_finite_differences(model) -> None:
    u0 = np.array([27.0, 31.0, 33.0, 29.0]) * MM
    base = model.equilibrium(u0)
    h = 1e-7
    dL = np.empty((4, 4))
    dT = np.empty((4, 4))
    for j in range(4):
        du = np.zeros(4)
        du[j] = h
        plus = model.equilibrium(u0 + du, start=base)
        minus = model.equilibrium(u0 - du, start=base)
        dL[:, j] = (plus.tendon_lengths - minus.tendon_lengths) / (2 * h)
        dT[:, j] = (plus.tendon_tensions - minus.tendon_tensions) / (2 * h)
    assert np.allclose(base.tendon_length_sensitivity, dL, rtol=1e-5, atol=1e-6)
    assert np.allclose(base.tendon_tension_sensitivity, dT, rtol=1e-5,
                       atol=1e-5 * np.abs(dT).max())


def test_rest_length_zero_is_a_cable_of_force_k_times_length(model) -> None:
    # Paper §4.2: the cone of eq. 9 with q_n = A_q drives each tendon through 0.
    eq = model.equilibrium([0.0, 30 * MM, 60 * MM, 30 * MM])
    k = model.geometry.stiffness[model.geometry.tendons]
    assert eq.tendon_lengths[0] > 0.0
    assert eq.tendon_tensions[0] == pytest.approx(k[0] * eq.tendon_lengths[0], rel=1e-12)
    assert eq.residual_force_N <= model.options.force_tolerance_N


def _with_contact(model: WristModel, inset_m: float, section: str = "round") -> WristModel:
    """The default mechanism with plate/carpal shapes whose contacts close at ``inset_m``."""
    import copy

    from wristctl.config import Where
    from wristctl.config.wrist import parse_wrist_config

    doc = copy.deepcopy(dict(model.config.raw))
    plate = {"width_m": 0.05, "thickness_m": 0.03, "node_inset_m": inset_m}
    doc["contact"] = {
        "stiffness_N_per_m": 1e5, "section": section, "rim_points": 12,
        "plates": {"forearm": {**plate, "facing": 1}, "palm": {**plate, "facing": -1}},
        "carpal": {"body": "carpal", "width_m": 0.02, "height_m": 0.06},
    }
    return WristModel.from_wrist_config(parse_wrist_config(doc, Where("<test contact>")))


def _without_contact(model: WristModel) -> WristModel:
    """The default mechanism with its body shapes removed (no contact at all)."""
    import copy

    from wristctl.config import Where
    from wristctl.config.wrist import parse_wrist_config

    doc = copy.deepcopy(dict(model.config.raw))
    doc.pop("contact", None)
    return WristModel.from_wrist_config(parse_wrist_config(doc, Where("<no contact>")))


# The press is chosen per case so that no contact point sits within 0.1 mm of its
# kink (gap 0) on the default mechanism; 2 mm put a rim point 0.04 mm from it on the
# identified model of issue 12.
@pytest.mark.parametrize(("seed", "section", "press_mm"), [(0, "round", 3.0),
                                                           (1, "square", 2.0)])
def test_contact_gradient_and_hessian_match_finite_differences(model, seed, section,
                                                               press_mm) -> None:
    # Plates 13 mm deep into the 30 mm gap: pressing the palm down and tilting it
    # closes palm-forearm and carpal contacts, with the bodies rotated (the
    # plane-normal rotation terms of the Hessian matter).
    m = _with_contact(model, 0.0135, section)
    rng = np.random.default_rng(seed)
    eq = m.equilibrium([20 * MM, 30 * MM, 40 * MM, 30 * MM])
    positions = eq.positions + rng.uniform(-0.5, 0.5, (2, 3)) * MM
    positions[1, 2] -= press_mm * MM
    rotations = matrix_from_rotation_vector(rng.uniform(-0.08, 0.08, (2, 3))) @ eq.rotations
    rest, gravity, wrench = eq.rest_length_all, m.default_gravity, np.zeros(6)
    ev = evaluate(m.geometry, positions, rotations, rest, gravity, wrench[:3], wrench[3:])
    active = ev.contact_forces > 0.0
    assert active.sum() >= 2, "the test state must press on contacts"
    assert np.abs(ev.contact.gap).min() > 1e-4, "and stay away from their kinks"
    _assert_derivatives_match(m, positions, rotations, rest, gravity, wrench, ev,
                              h1=1e-7, h=1e-5, rtol=1e-5)


def test_contact_limits_the_tilt_and_reports_itself(model) -> None:
    free = _without_contact(model).equilibrium([0.0, 30 * MM, 60 * MM, 30 * MM])
    m = _with_contact(model, 0.012)
    eq = m.equilibrium([0.0, 30 * MM, 60 * MM, 30 * MM])
    tilt = lambda e: np.linalg.norm(e.palm_tilt_twist[0])  # noqa: E731
    assert eq.active_contacts and "palm-forearm" in eq.active_contacts
    assert tilt(eq) < tilt(free) - 0.1
    # Penetration is the force over the penalty stiffness: the stated model error.
    f, gap = eq.contact_forces, eq.contact_gaps
    on = f > 0
    assert np.allclose(f[on], -gap[on] * m.geometry.contacts.stiffness)
    doc = eq.to_json()
    assert doc["contacts"]["active"] == list(eq.active_contacts)
    assert sum(doc["contacts"]["pair_force_N"].values()) == pytest.approx(f.sum())
    # Equilibrium including the contact forces, rebuilt from the JSON.
    for body, (force, moment) in independent_residuals(doc).items():
        assert np.abs(force).max() < 1e-6 and np.abs(moment).max() < 1e-7, body
    assert eq.stable


def test_rotate_and_mean_quaternion_agree_with_the_matrix_forms() -> None:
    from wristctl.statics.rotations import (
        matrix_from_quaternion,
        mean_quaternion,
        quaternion_from_matrix,
        rotate_quaternion,
    )

    rng = np.random.default_rng(7)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        q = q if q[0] >= 0 else -q
        phi = rng.normal(size=3) * 0.3
        want = quaternion_from_matrix(matrix_from_rotation_vector(phi) @ matrix_from_quaternion(q))
        np.testing.assert_allclose(rotate_quaternion(phi, q), want, atol=1e-12)
        assert rotate_quaternion(np.zeros(3), q) is q
        np.testing.assert_allclose(mean_quaternion(np.array([q, -q, q])), q, atol=1e-15)
    with pytest.raises(ValueError, match=r"shape \(n, 4\)"):
        mean_quaternion(np.zeros((0, 4)))


def test_batch_rotation_helpers_agree_with_the_single_ones() -> None:
    """rotations.py's row-wise and plain-float helpers (the fit's residual, the
    reference solver's step) against the single-rotation functions they stand for."""
    from wristctl.statics.rotations import (
        matrix_from_quaternion,
        quaternion_from_matrix,
        quaternion_multiply,
        quaternions_multiply,
        rotation_vectors_from_quaternions,
        small_rotation_matrix,
    )

    rng = np.random.default_rng(11)
    phi = rng.uniform(-1.5, 1.5, (20, 3))
    phi[0] = 0.0
    phi[1] = [1e-6, -2e-6, 3e-7]  # the series branch
    for v in phi:
        R = matrix_from_rotation_vector(v)
        assert np.allclose(small_rotation_matrix(*v), R, atol=1e-15)
        q = quaternion_from_matrix(R)
        assert np.allclose(rotation_vectors_from_quaternions(np.array([q, -q])), [v, v],
                           atol=1e-12)
    p = np.array([quaternion_from_matrix(matrix_from_rotation_vector(v)) for v in phi])
    q = p[::-1]
    pq = quaternions_multiply(p, q)
    for a, b, ab in zip(p, q, pq, strict=True):
        assert np.allclose(ab, quaternion_multiply(a, b), atol=1e-15)
        assert np.allclose(matrix_from_quaternion(ab),
                           matrix_from_quaternion(a) @ matrix_from_quaternion(b), atol=1e-12)


def test_the_json_names_the_contact_shapes_and_their_sampling() -> None:
    """A report can be checked on its own: the outlines and how they were sampled."""
    model = WristModel.from_config()
    spec = model.config.contact
    shapes = model.equilibrium().to_json()["contacts"]["shapes"]
    assert shapes["section"] == spec.section == "round"
    assert shapes["rim_points"] == spec.rim_points
    assert [p["body"] for p in shapes["plates"]] == [p.body for p in spec.plates]
    assert shapes["plates"][0]["width_m"] == spec.plates[0].width_m
    assert shapes["carpal"]["height_m"] == spec.carpal.height_m
    assert shapes["faces"] == "infinite planes"
