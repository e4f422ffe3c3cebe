"""The table build's lean equilibrium quantities against their references (issue 13).

``EquilibriumResult.radial_stiffness_from_hessian`` and ``palm_rotation_sensitivity``
(one inverse of the Hessian), the tendons-only ∂g/∂L0, and ``ClosedFormSolver``'s 2 × 2
step must equal the reference formulas to rounding on seeded states, on both statics
backends.
"""

from __future__ import annotations

import numpy as np
import pytest

from wristctl.kinematics.exact import ClosedFormSolver, ExactSolver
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


def test_radial_stiffness_from_the_hessian_inverse_equals_the_condensed_one(model):
    for eq in _states(model):
        assert eq.radial_stiffness_from_hessian == pytest.approx(eq.radial_stiffness,
                                                                 rel=1e-12)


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
        np.testing.assert_allclose(ClosedFormSolver._solve2(A, b),
                                   ExactSolver._solve2(A, b), rtol=1e-10, atol=1e-12)
    with pytest.raises(np.linalg.LinAlgError):
        ClosedFormSolver._solve2(np.array([[1.0, 2.0], [2.0, 4.0]]), np.ones(2))
