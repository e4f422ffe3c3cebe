"""Tendon-space kinematics: forward map, the three inverse methods, constraints, CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wristctl.cli import main
from wristctl.errors import UnreachableTarget
from wristctl.kinematics import (
    InverseKinematics,
    KinematicsTable,
    TableResolution,
    TwistError,
    forward,
    orientation_from_quaternion,
    tilt_motor_jacobian,
)
from wristctl.kinematics.actuation import ActuationMap, MotorKind
from wristctl.kinematics.constraints import Constraint, motor_range
from wristctl.kinematics.table import config_hash
from wristctl.statics import WristModel
from wristctl.statics.rotations import (
    matrix_from_rotation_vector,
    quaternion_from_matrix,
    quaternion_from_tilt,
    quaternion_multiply,
    swing_twist,
    tilt_from_rotation_jacobian,
    tilt_of_rotation,
    tilt_rotation_jacobian,
)

DEG = math.pi / 180.0
COARSE = TableResolution(n_tilt=5, n_d3=7)
TABLE_TILT = 0.4  # rad, half-width of the coarse test table


@pytest.fixture(scope="module")
def model() -> WristModel:
    return WristModel.from_config()


@pytest.fixture(scope="module")
def ik(model: WristModel, tmp_path_factory: pytest.TempPathFactory) -> InverseKinematics:
    """No motor limits; a coarse table in a temporary cache."""
    return InverseKinematics(model, cache_directory=tmp_path_factory.mktemp("ikcache"),
                             table_resolution=COARSE, table_tilt_limit_rad=TABLE_TILT,
                             progress=False)


@pytest.fixture(scope="module")
def amap(model: WristModel) -> ActuationMap:
    return ActuationMap.from_config(model.config)


# -- targets ------------------------------------------------------------------------


@pytest.mark.parametrize("q", [[0.0, 0.0, 0.0, 0.0], [1.0, 0.1, 0.0, 0.0],
                               [math.nan, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
def test_malformed_quaternions_are_value_errors(ik: InverseKinematics, q: list[float]) -> None:
    with pytest.raises(ValueError, match="quaternion"):
        ik.solve(q, 800.0)


def test_twist_is_rejected_by_name_or_projected(ik: InverseKinematics) -> None:
    twist = np.array([math.cos(2.5 * DEG), 0.0, 0.0, math.sin(2.5 * DEG)])  # 5 deg
    q = quaternion_multiply(quaternion_from_tilt(0.1, 0.05), twist)
    with pytest.raises(TwistError, match="twist") as info:
        ik.solve(q, 300.0)
    assert info.value.constraint == "twist"
    assert info.value.twist_rad == pytest.approx(5 * DEG)
    tgt = orientation_from_quaternion(q, project_twist=True)
    assert tgt.dropped_twist_rad == pytest.approx(5 * DEG)
    np.testing.assert_allclose(tgt.tilt, [0.1, 0.05], atol=1e-12)
    r = ik.solve(q, 300.0, project_twist=True)
    assert r.dropped_twist_rad == pytest.approx(5 * DEG)
    assert r.tilt_error_rad <= 1e-6


def test_stiffness_arguments_are_validated(ik: InverseKinematics) -> None:
    for kwargs in ({}, {"level": 1.5}, {"level": -0.1}):
        with pytest.raises(ValueError, match=r"stiffness|level"):
            ik.solve(np.zeros(2), **kwargs)
    with pytest.raises(ValueError, match="stiffness"):
        ik.solve(np.zeros(2), -5.0)
    with pytest.raises(ValueError, match="method"):
        ik.solve(np.zeros(2), 800.0, method="magic")


# -- forward ------------------------------------------------------------------------


def test_forward_signs_follow_the_conventions(model: WristModel) -> None:
    tilt1, _ = forward(model, [0.2, 0.0, 0.0]).palm_tilt_twist
    tilt2, _ = forward(model, [0.0, 0.2, 0.0]).palm_tilt_twist
    assert tilt1[0] > 0.05 and abs(tilt1[1]) < 1e-9
    assert tilt2[1] > 0.05 and abs(tilt2[0]) < 1e-9
    soft = forward(model, [0.0, 0.0, -0.002]).radial_stiffness
    stiff = forward(model, [0.0, 0.0, 0.002]).radial_stiffness
    assert soft < model.neutral.radial_stiffness < stiff


def test_tilt_jacobian_matches_finite_differences(model: WristModel, amap: ActuationMap) -> None:
    m0 = np.array([0.6, -0.4, 0.003])
    eq = forward(model, m0, actuation=amap)
    J = tilt_motor_jacobian(eq, amap)[:2]
    for j, h in enumerate((1e-5, 1e-5, 1e-7)):
        d = np.zeros(3)
        d[j] = h
        tp, _ = forward(model, m0 + d, actuation=amap, start=eq).palm_tilt_twist
        tm, _ = forward(model, m0 - d, actuation=amap, start=eq).palm_tilt_twist
        np.testing.assert_allclose(J[:, j], (tp - tm) / (2 * h), rtol=1e-4, atol=1e-6)


def test_closed_form_tilt_matches_swing_twist() -> None:
    """The inverse's closed-form tilt of a rotation matrix and its analytic derivative
    agree with swing_twist and its central differences (seeded rotations, zero tilt and
    pure twist included)."""
    rng = np.random.default_rng(7)
    phis = [*rng.normal(scale=0.5, size=(100, 3)), np.zeros(3), np.array([0.0, 0.0, 0.3]),
            np.array([1e-10, 0.0, -0.2])]
    for phi in phis:
        R = matrix_from_rotation_vector(phi)
        q = quaternion_from_matrix(R)
        tilt, _ = swing_twist(q)
        np.testing.assert_allclose(tilt_of_rotation(R), tilt, rtol=0.0, atol=1e-14)
        np.testing.assert_allclose(tilt_rotation_jacobian(R), tilt_from_rotation_jacobian(q)[:2],
                                   rtol=0.0, atol=1e-8)


# -- exact --------------------------------------------------------------------------

reachable_motors = st.tuples(
    st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-0.003, 0.003)
)


@settings(max_examples=12, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(reachable_motors)
def test_exact_inverts_forward(ik: InverseKinematics, motors: tuple[float, float, float]) -> None:
    # Validity rule: |θ| ≤ 0.5 rad and |d3| ≤ 3 mm keep every constraint satisfied with
    # the default (identified Table 2) mechanism: tendon lengths ≥ 26 mm, tensions
    # ≥ 0.6 N, no contact within 2 mm (on a 7 x 7 x 5 grid of that box); asserted here.
    m = np.array(motors)
    eq = forward(ik.model, m)
    assert np.min(eq.tendon_lengths) > 0.02 and np.min(eq.tendon_tensions) > 0.5
    assert np.min(eq.contact_gaps) > 1e-3
    r = ik.solve(eq.palm_quaternion, eq.radial_stiffness, method="exact")
    assert r.tilt_error_rad <= 1e-6
    assert abs(r.stiffness_error) <= 1e-6
    np.testing.assert_allclose(r.motors, m, atol=1e-6)


def test_exact_far_target_from_neutral(model: WristModel) -> None:
    fresh = InverseKinematics(model, progress=False)
    # 23 deg, near the edge of the workspace at 260 N/m (limit ~31 deg about x).
    r = fresh.solve(np.array([20 * DEG, -12 * DEG]), 260.0)
    assert r.tilt_error_rad <= 1e-6
    assert abs(r.stiffness_error) <= 1e-8
    assert np.all(r.tensions_N >= model.config.limits.tension_min_N)


def test_symmetric_targets_give_symmetric_motors(ik: InverseKinematics) -> None:
    a = ik.solve(np.array([0.25, 0.0]), 300.0).motors
    b = ik.solve(np.array([-0.25, 0.0]), 300.0).motors
    np.testing.assert_allclose([b[0], b[1], b[2]], [-a[0], a[1], a[2]], atol=1e-7)
    assert abs(a[1]) < 1e-7
    c = ik.solve(np.array([0.2, 0.1]), 280.0).motors
    d = ik.solve(np.array([0.1, 0.2]), 280.0).motors
    np.testing.assert_allclose([d[1], d[0], d[2]], c, atol=1e-7)


def test_levels_span_the_reachable_range(ik: InverseKinematics) -> None:
    tilt = np.array([0.2, -0.1])
    rng = ik.stiffness_range(tilt)
    k0 = ik.solve(tilt, level=0.0).radial_stiffness_N_per_m
    k5 = ik.solve(tilt, level=0.5).radial_stiffness_N_per_m
    k1 = ik.solve(tilt, level=1.0).radial_stiffness_N_per_m
    assert k0 == pytest.approx(rng.k_min_N_per_m, rel=1e-6)
    assert k1 == pytest.approx(rng.k_max_N_per_m, rel=1e-6)
    assert k5 == pytest.approx(math.sqrt(k0 * k1), rel=1e-6)


# -- constraints --------------------------------------------------------------------


def _assert_nearest_is_reachable(ik: InverseKinematics, err: UnreachableTarget,
                                 upper: bool) -> None:
    """The nearest target an error names is reachable (a hair inside its bound)."""
    near = err.nearest
    assert isinstance(near, dict)
    r = ik.solve(np.array(near["tilt_rad"]),
                 near["radial_stiffness_N_per_m"] * (1 - 1e-9 if upper else 1 + 1e-9))
    assert r.tilt_error_rad <= 1e-6


def test_too_stiff_closes_the_body_contact(ik: InverseKinematics) -> None:
    # Shortening the tendons pulls the palm onto the forearm: on the default mechanism
    # the plates touch (tendons ~23 mm node to node) long before 3 mm of tendon remain.
    with pytest.raises(UnreachableTarget) as info:
        ik.solve(np.array([0.2, 0.0]), 1e5)
    assert info.value.constraint == "body contact"
    _assert_nearest_is_reachable(ik, info.value, upper=True)


def test_too_stiff_violates_remaining_length_when_it_binds(tmp_path) -> None:
    # The rule is on the node-to-node length, and the plates touch at 2 x 11.5 mm of
    # node inset: with 25 mm to remain, the rule binds before the contact.
    overlay = tmp_path / "long_remainder.yaml"
    overlay.write_text("limits: {min_remaining_tendon_length_m: 0.025}\n")
    rl = InverseKinematics(WristModel.from_config(overlays=(overlay,)), progress=False)
    with pytest.raises(UnreachableTarget) as info:
        rl.solve(np.array([0.2, 0.0]), 1e5)
    assert info.value.constraint == "remaining tendon length"
    _assert_nearest_is_reachable(rl, info.value, upper=True)


def test_too_soft_violates_minimum_tension(ik: InverseKinematics) -> None:
    with pytest.raises(UnreachableTarget) as info:
        ik.solve(np.array([0.2, 0.0]), 5.0)
    assert info.value.constraint == "minimum tendon tension"
    _assert_nearest_is_reachable(ik, info.value, upper=False)


def test_constraints_are_named_by_the_enum(ik: InverseKinematics) -> None:
    """Bindings and violations are :class:`Constraint` members (motor ranges spelled by
    ``motor_range``); their text, and so every message, is the plain name."""
    r = ik.exact.stiffness_range(np.zeros(2))
    assert r.binding_min is Constraint.TENSION_MIN and r.binding_max is Constraint.CONTACT
    t = ik.table.stiffness_range(np.zeros(2), ik.limits)
    assert t is not None and t[2] is Constraint.TENSION_MIN
    with pytest.raises(UnreachableTarget) as info:
        ik.solve(np.array([0.2, 0.0]), 5.0)
    assert info.value.constraint is Constraint.TENSION_MIN
    assert str(info.value).startswith("unreachable target (minimum tendon tension): ")
    assert motor_range("M3") == "motor range M3"
    assert ik.actuation.motor_kinds == (MotorKind.CAPSTAN, MotorKind.CAPSTAN, MotorKind.SCREW)
    assert [str(k) for k in ik.actuation.motor_kinds] == ["capstan", "capstan", "screw"]


@pytest.mark.parametrize("tilt_rad", [(0.0, 0.0), (0.3, 0.0), (-0.2, 0.25), (0.1, -0.35)])
def test_range_bounds_lie_on_the_constraint_that_binds(ik: InverseKinematics,
                                                       tilt_rad: tuple[float, float]) -> None:
    """Each bound of the screw range is a feasible state within the search's 1e-10 m
    of an infeasible one: a probe 3e-10 m further out violates the binding constraint
    (a closing contact, a slack tendon), whichever way the search got there."""
    ex = ik.exact
    tilt = np.array(tilt_rad)
    found = ex.search_range(tilt)
    assert not found.range.empty
    j = ex._screw[0]
    for state, outward, binding in ((found.low, -1.0, found.range.binding_min),
                                    (found.high, 1.0, found.range.binding_max)):
        assert state is not None and ex.score(state) >= 0.0
        if str(binding).startswith("motor range"):
            continue  # the window's end, not a constraint
        beyond = ex.solve_tilt(tilt, float(state.motors[j]) + outward * 3e-10, state)
        assert ex.score(beyond) < 0.0, (binding, ex.margins(beyond))
        assert ex.binding(beyond) == binding


def test_maximum_tension(tmp_path) -> None:
    overlay = tmp_path / "low_tension.yaml"
    # The default's tendons carry a few newtons; 3 N binds before the contact does.
    overlay.write_text("limits: {tension_max_N: 3.0}\n")
    m = WristModel.from_config(overlays=(overlay,))
    low = InverseKinematics(m, progress=False)
    with pytest.raises(UnreachableTarget) as info:
        low.solve(np.array([0.1, 0.0]), 600.0)
    assert info.value.constraint == "maximum tendon tension"
    k = info.value.nearest["radial_stiffness_N_per_m"]
    r = low.solve(np.array([0.1, 0.0]), k * (1 - 1e-9))
    assert np.max(r.tensions_N) <= 3.0 + 1e-6


def test_motor_range(model: WristModel) -> None:
    limited = InverseKinematics(model, motor_limits={"M1": (-0.5, 0.5)}, progress=False)
    with pytest.raises(UnreachableTarget) as info:
        limited.solve(np.array([0.3, 0.0]), 250.0)
    assert info.value.constraint == "motor range M1"
    near = info.value.nearest
    assert 0.1 < near["tilt_rad"][0] < 0.3
    r = limited.solve(np.array(near["tilt_rad"]) * (1 - 1e-6), 250.0)
    assert r.motors[0] <= 0.5


def test_every_result_is_checked_on_the_statics(ik: InverseKinematics, monkeypatch) -> None:
    # A method that commands a state beyond the limits (14.5 mm of nut travel leaves
    # ~1 mm rest lengths and pulls the palm onto the forearm) is caught by the forward
    # check in solve(); the contact is the first constraint it names.
    linear = ik.linear
    monkeypatch.setattr(linear, "motors", lambda tilt, st: (np.array([0.0, 0.0, 0.0145]),
                                                            1000.0))
    m, _ = ik.motors(np.zeros(2), 1000.0, method="linear")  # the fast path is unchecked
    assert m[2] == 0.0145
    with pytest.raises(UnreachableTarget) as info:
        ik.solve(np.zeros(2), 1000.0, method="linear")
    assert info.value.constraint == "body contact"


def test_reachable_tilt_shrinks_as_stiffness_rises(ik: InverseKinematics) -> None:
    # Along x the stiffest reachable state falls from 684 N/m upright to ~270 N/m at
    # 30 deg (the plates touch), so the ROM shrinks over that band (Fig. 10's trade-off:
    # about 26, 16 and 9 deg at these stiffnesses).
    tilts = [ik.max_tilt(0.0, k, limit_rad=1.0, iterations=8)
             for k in (300.0, 400.0, 500.0)]
    assert tilts[0] > tilts[1] > tilts[2] > 0.0


# -- table and linear -----------------------------------------------------------------


def test_table_against_exact(ik: InverseKinematics) -> None:
    rng = np.random.default_rng(7)
    for _ in range(8):
        # |tilt| ≤ 16 deg, where 230..330 N/m are reachable on the default mechanism
        tilt = rng.uniform(-0.2, 0.2, 2)
        k = float(np.exp(rng.uniform(np.log(230.0), np.log(330.0))))
        t = ik.solve(tilt, k, method="table")
        e = ik.solve(tilt, k, method="exact")
        # coarse 5 x 5 x 7 test table: a few tenths of a degree, a few percent
        assert t.tilt_error_rad <= 0.5 * DEG
        assert abs(t.stiffness_error) <= 0.06
        np.testing.assert_allclose(t.motors[:2], e.motors[:2], atol=0.02)


def test_table_fast_path_reports_unreachable(ik: InverseKinematics) -> None:
    with pytest.raises(UnreachableTarget) as info:
        ik.motors(np.array([0.1, 0.0]), 1e6, method="table")
    assert info.value.constraint == "body contact"
    with pytest.raises(UnreachableTarget, match="tilt"):
        ik.motors(np.array([0.9, 0.0]), 250.0, method="table")


def test_table_cache_is_keyed_by_configuration(model: WristModel, amap: ActuationMap,
                                               tmp_path, monkeypatch) -> None:
    calls = []
    real = KinematicsTable.build

    def counting(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(KinematicsTable, "build", counting)
    res = TableResolution(3, 3)
    a = KinematicsTable.load_or_build(model, amap, resolution=res, directory=tmp_path,
                                      tilt_limit_rad=0.1, progress=False)
    b = KinematicsTable.load_or_build(model, amap, resolution=res, directory=tmp_path,
                                      tilt_limit_rad=0.1, progress=False)
    assert len(calls) == 1 and a.key == b.key
    np.testing.assert_array_equal(a.data, b.data)
    overlay = tmp_path / "stiffer.yaml"
    overlay.write_text("elements: [{name: q5, stiffness_N_per_m: 880.0}]\n")
    other = WristModel.from_config(overlays=(overlay,))
    g = model.default_gravity
    assert config_hash(other, res, g, 0.1) != config_hash(model, res, g, 0.1)
    KinematicsTable.load_or_build(other, amap, resolution=res, directory=tmp_path,
                                  tilt_limit_rad=0.1, progress=False)
    assert len(calls) == 2


def test_table_key_ignores_last_bit_differences_of_computed_inputs(model: WristModel) -> None:
    """Gravity rotated by a mount comes through cos/sin, whose last bits differ between
    CPUs: the same table must get the same key; a real change a new one."""
    res = TableResolution(3, 3)
    g = np.array([0.0, -9.81 * np.sin(0.3), -9.81 * np.cos(0.3)])
    other_cpu = g * (1.0 + np.array([2.2e-16, -4.4e-16, 1.1e-16])) + np.array([6e-16, 0.0, 0.0])
    assert config_hash(model, res, other_cpu, 0.1) == config_hash(model, res, g, 0.1)
    assert config_hash(model, res, g, 0.1 * (1 + 2.2e-16)) == config_hash(model, res, g, 0.1)
    moved = g + np.array([0.0, 1e-6, 0.0])
    assert config_hash(model, res, moved, 0.1) != config_hash(model, res, g, 0.1)
    assert config_hash(model, res, g, 0.1 + 1e-9) != config_hash(model, res, g, 0.1)


def test_table_build_shows_progress(model: WristModel, amap: ActuationMap, capsys) -> None:
    KinematicsTable.build(model, amap, resolution=TableResolution(3, 3),
                          gravity=model.default_gravity, tilt_limit_rad=0.1, progress=True)
    assert "building IK table: 9/9 grid points" in capsys.readouterr().err


def test_linear_round_trip_within_its_tolerance(ik: InverseKinematics) -> None:
    for tilt, k in (((0.15, -0.1), 300.0), ((-0.2, 0.15), 260.0), ((0.0, 0.3), 250.0)):
        r = ik.solve(np.array(tilt), k, method="linear")
        assert r.tilt_error_rad <= 1.0 * DEG
        assert abs(r.stiffness_error) <= 0.15


# -- CLI ------------------------------------------------------------------------------


def test_cli_ik_json(capsys) -> None:
    assert main(["ik", "--tilt-deg", "8", "-4", "--stiffness", "300", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc["motors"]) == {"m1_rad", "m2_rad", "m3_m"}
    assert doc["method"] == "exact"
    assert doc["achieved"]["radial_stiffness_N_per_m"] == pytest.approx(300.0, rel=1e-8)
    assert len(doc["rest_lengths_m"]) == 4 and len(doc["tensions_N"]) == 4
    assert doc["orientation_error_deg"] < 1e-2 and abs(doc["stiffness_error_pct"]) < 1e-6
    assert doc["motors"]["m1_rad"] > 0 > doc["motors"]["m2_rad"]


@pytest.mark.parametrize("argv", [
    ["ik", "--tilt-deg", "5", "0"],
    ["ik", "--tilt-deg", "5", "0", "--stiffness", "800", "--level", "0.5"],
    ["ik", "--quat", "2", "0", "0", "0", "--stiffness", "800"],
    ["ik", "--tilt-deg", "5", "0", "--level", "2"],
])
def test_cli_ik_bad_arguments_exit_2(argv: list[str], capsys) -> None:
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    assert code == 2


def test_cli_ik_unreachable_exits_1(capsys) -> None:
    # 600 N/m at 20 deg: the plates touch first (reachable there: ~225..330 N/m).
    assert main(["ik", "--tilt-deg", "20", "0", "--stiffness", "600"]) == 1
    err = capsys.readouterr().err
    assert "body contact" in err and "nearest reachable" in err


def test_cli_ik_motor_range_exits_1(tmp_path, capsys) -> None:
    import yaml

    from wristctl.paths import default_config_file

    doc = yaml.safe_load(default_config_file("motors.yaml").read_text())
    doc["motors"][0]["position_limits_rad"] = [-0.5, 0.5]
    narrow = tmp_path / "motors.yaml"
    narrow.write_text(yaml.safe_dump(doc))
    assert main(["ik", "--tilt-deg", "20", "0", "--stiffness", "250",
                 "--motors", str(narrow)]) == 1
    assert "motor range M1" in capsys.readouterr().err


def test_cli_workspace_at_tilt_and_plot(tmp_path, capsys) -> None:
    out = tmp_path / "range.png"
    assert main(["workspace", "--tilt-deg", "10", "0", "--json", "--plot", str(out)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["reachable"] and doc["k_min_N_per_m"] < doc["k_max_N_per_m"]
    assert out.stat().st_size > 1000


def test_table_u_interpolation_is_scipys_monotone_cubic() -> None:
    """The table's inverse along the stiffness axis is the PCHIP of its nodes (scipy's
    PchipInterpolator as the reference), inverted exactly for log K."""
    from scipy.interpolate import PchipInterpolator

    from wristctl.kinematics.table import pchip_inverse

    rng = np.random.default_rng(7)
    for _ in range(200):
        n = int(rng.integers(3, 12))
        u = np.sort(rng.random(n))
        u[0], u[-1] = 0.0, 1.0
        lk = np.cumsum(rng.random(n) + 0.01)
        motors = rng.normal(size=(3, n)).cumsum(axis=1)
        target = float(rng.uniform(lk[0], lk[-1]))
        us, m = pchip_inverse(u, lk, motors, target, 0.0, 1.0)
        # The root is found to 1e-11 in log K (a relative stiffness error of 1e-11).
        assert float(PchipInterpolator(u, lk)(us)) == pytest.approx(target, abs=2e-11)
        assert np.allclose(PchipInterpolator(u, motors, axis=1)(us), m, rtol=0, atol=1e-12)
