"""The lean equilibrium quantities against their reference formulas.

``EquilibriumResult.radial_stiffness`` and ``palm_rotation_sensitivity`` (one inverse
of the Hessian), the tendons-only ∂g/∂L0, the exact inverse's tilt Jacobian and its
2 × 2 step must equal the textbook formulas (the condensed stiffness's inverse, the
full state sensitivity, swing–twist, ``np.linalg.solve``) to rounding on seeded
states, on both statics backends.
"""

from __future__ import annotations

import numpy as np
import pytest

from wristctl.kinematics.actuation import ActuationMap
from wristctl.kinematics.constraints import Limits
from wristctl.kinematics.exact import ExactSolver
from wristctl.kinematics.forward import tilt_motor_jacobian
from wristctl.statics import WristModel
from wristctl.statics.backend import ENV_VAR
from wristctl.statics.energy import rest_length_sensitivity


@pytest.fixture(scope="module", params=["numba", "numpy"])
def model(request: pytest.FixtureRequest) -> WristModel:
    mp = pytest.MonkeyPatch()
    mp.setenv(ENV_VAR, request.param)
    try:
        return WristModel.from_config()
    finally:
        mp.undo()


def _states(model: WristModel, n: int = 12) -> list:
    rng = np.random.default_rng(20261216)
    out = []
    for _ in range(n):
        u = model.neutral_rest_lengths * (1.0 + rng.uniform(-0.03, 0.01, 4))
        out.append(model.equilibrium(u, start=model.neutral))
    return out


def test_radial_stiffness_equals_the_condensed_stiffness_inverse(model):
    """The mean of 1 / (nᵀ C n) over x, y and the bisector, C the translational block of
    the inverse of the condensed 6 × 6 palm stiffness (the reference formula)."""
    ns = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0]]) / [[1.0], [1.0],
                                                                         [np.sqrt(2.0)]]
    for eq in _states(model):
        c = np.linalg.inv(eq.palm_stiffness_matrix)[:3, :3]
        ref = float(np.mean([1.0 / (n @ c @ n) for n in ns]))
        assert eq.radial_stiffness == pytest.approx(ref, rel=1e-10)
        assert eq.directional_stiffness([0.0, 0.0, 1.0]) == pytest.approx(
            1.0 / c[2, 2], rel=1e-10)


def test_exact_inverse_tilt_and_jacobian_equal_swing_twist(model):
    """The closed-form tilt equals swing–twist, and its Jacobian the implicit
    differentiation through the swing–twist rows, to rounding."""
    amap = ActuationMap.from_config(model.config)
    solver = ExactSolver(model, amap, Limits.from_config(model.config, amap.motor_names))
    rng = np.random.default_rng(11)
    for _ in range(6):
        m = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), 0.0])
        state = solver.evaluate(m, model.neutral)
        tilt, _ = state.eq.palm_tilt_twist
        np.testing.assert_allclose(state.tilt, tilt, rtol=0.0, atol=1e-12)
        ref = tilt_motor_jacobian(state.eq, amap)[:2]
        got = state.tilt_jacobian(amap)
        assert np.max(np.abs(got - ref)) <= 1e-8 * np.max(np.abs(ref))


def test_palm_rotation_sensitivity_equals_the_state_sensitivity_rows(model):
    p = 6 * model.geometry.palm + 3
    for eq in _states(model):
        ref = eq.state_sensitivity[p:p + 3]
        got = eq.palm_rotation_sensitivity()
        assert got.shape == ref.shape
        assert np.max(np.abs(got - ref)) <= 1e-12 * np.max(np.abs(ref))


def test_tendon_gradient_sensitivity_equals_the_reference(model):
    for eq in _states(model):
        ev = eq._sol.evaluation
        ref = rest_length_sensitivity(model.geometry, ev)
        got = model._tendon_gradient_sensitivity(ev)
        assert np.max(np.abs(got - ref)) <= 1e-13 * np.max(np.abs(ref))


def test_closed_form_2x2_step_equals_numpy_and_rejects_singular():
    rng = np.random.default_rng(7)
    for _ in range(50):
        A, b = rng.normal(size=(2, 2)), rng.normal(size=2)
        np.testing.assert_allclose(ExactSolver._solve2(A, b), np.linalg.solve(A, b),
                                   rtol=1e-10, atol=1e-12)
    with pytest.raises(np.linalg.LinAlgError):
        ExactSolver._solve2(np.array([[1.0, 2.0], [2.0, 4.0]]), np.ones(2))
