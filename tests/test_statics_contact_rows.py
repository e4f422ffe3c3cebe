"""The contacts' derivatives asked for a few contacts at a time.

A solve of the numpy reference asks for ``∂g/∂q`` of the closed contacts only and for
the rates along a step of the contacts that step can reach
(:class:`~wristctl.statics.contact.ContactKinematics`).  These tests hold each of those
answers to its definition on the built-in mechanism (planes, the corners' round
readings and the openings' cylinders): the rows against finite differences of the
gaps, a subset's rows and rates against the full rows, and the reach test against
the rates themselves.
"""

from __future__ import annotations

import numpy as np
import pytest

from wristctl.statics import WristModel, backend
from wristctl.statics.contact import contact_kinematics
from wristctl.statics.rotations import matrix_from_rotation_vector

MM = 1e-3


@pytest.fixture(scope="module")
def model() -> WristModel:
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(backend.ENV_VAR, "numpy")
        return WristModel.from_config()


def _states(model: WristModel, seed: int):
    """Equilibria across the workspace, bodies then nudged off them (so that the
    gaps spread over both signs near the rims)."""
    rng = np.random.default_rng(seed)
    u0 = model.neutral_rest_lengths
    for _ in range(3):
        eq = model.equilibrium(u0 + rng.uniform(-4 * MM, 4 * MM, u0.size))
        pos = eq.positions + rng.normal(0.0, 0.3 * MM, eq.positions.shape)
        rot = np.array([matrix_from_rotation_vector(rng.normal(0.0, 0.01, 3)) @ R
                        for R in eq.rotations])
        yield pos, rot


def _moved(pos, rot, q):
    q = q.reshape(-1, 6)
    return pos + q[:, :3], np.array([matrix_from_rotation_vector(w) @ R
                                     for w, R in zip(q[:, 3:], rot, strict=True)])


@pytest.mark.parametrize("seed", range(3))
def test_the_rows_are_the_gaps_derivatives(model, seed) -> None:
    cs = model.geometry.contacts
    assert cs.cylinder is not None and np.any(cs.cylinder), "the default has cylinders"
    h = 1e-7
    for pos, rot in _states(model, seed):
        ck = contact_kinematics(cs, pos, rot)
        n = 6 * pos.shape[0]
        fd = np.empty((cs.size, n))
        for j, e in enumerate(np.eye(n)):
            plus = contact_kinematics(cs, *_moved(pos, rot, h * e)).gap
            minus = contact_kinematics(cs, *_moved(pos, rot, -h * e)).gap
            fd[:, j] = (plus - minus) / (2 * h)
        # Central differences of gaps of tens of mm: error ~h² |∂³g| plus rounding
        # ~eps·|g|/h, both far below 1e-6 of a unit-size derivative.
        assert np.abs(fd - ck.rows).max() <= 1e-6


@pytest.mark.parametrize("seed", range(3))
def test_a_subsets_rows_and_rates_are_the_full_rows(model, seed) -> None:
    cs = model.geometry.contacts
    rng = np.random.default_rng(100 + seed)
    for pos, rot in _states(model, seed):
        full = contact_kinematics(cs, pos, rot).rows
        index = np.sort(rng.choice(cs.size, size=17, replace=False))
        ck = contact_kinematics(cs, pos, rot)  # nothing computed yet
        assert np.abs(ck.rows_of(index) - full[index]).max() <= 1e-15
        step = rng.normal(0.0, 1e-3, full.shape[1])
        # The same products in another order: rounding of |row|·|step| ~ 1e-3.
        assert np.abs(ck.gap_change(step, index) - full[index] @ step).max() <= 1e-15


@pytest.mark.parametrize("seed", range(3))
def test_the_reach_never_leaves_out_a_contact_the_step_can_close(model, seed) -> None:
    cs = model.geometry.contacts
    rng = np.random.default_rng(200 + seed)
    left_out = 0
    for pos, rot in _states(model, seed):
        ck = contact_kinematics(cs, pos, rot)
        rows = ck.rows
        for scale in (1e-5, 1e-4, 1e-3, 1e-2):
            step = rng.normal(0.0, scale, rows.shape[1])
            near = ck.within_reach(step)
            outside = np.setdiff1d(np.arange(cs.size), near)
            # Every contact left out is open and the linear step cannot close it.
            assert np.all(ck.gap[outside] > 0.0)
            assert np.all(np.abs(rows[outside] @ step) < ck.gap[outside])
            assert np.all(np.isin(np.flatnonzero(ck.gap <= 0.0), near))
            left_out += outside.size
        # The shortest rotation that closes an open contact one and a half times over
        # (the bound's lever terms at their tightest): that contact is within reach.
        rot_only = np.tile(np.r_[np.zeros(3), np.ones(3)], rows.shape[1] // 6)
        for c in rng.choice(np.flatnonzero(ck.gap > 0.0), size=20, replace=False):
            w = rows[c] * rot_only
            step = -1.5 * ck.gap[c] * w / (w @ w)
            assert c in ck.within_reach(step)
    assert left_out > 0, "the test must have steps short of some contacts"


def test_kinematics_from_rows_answer_from_them(model) -> None:
    cs = model.geometry.contacts
    pos, rot = next(_states(model, 0))
    lazy = contact_kinematics(cs, pos, rot)
    given = type(lazy)(lazy.gap, lazy.normal, lazy.lever, lazy.offset_from_plane_body,
                       lazy.rows.copy())
    step = np.linspace(-1e-3, 1e-3, lazy.rows.shape[1])
    index = np.arange(0, cs.size, 5)
    assert np.array_equal(given.rows_of(index), lazy.rows[index])
    assert np.array_equal(given.within_reach(step), np.arange(cs.size))
    with pytest.raises(ValueError, match="no blocks"):
        given.blocks_of(index)
    with pytest.raises(ValueError, match="needs its rows"):
        type(lazy)(lazy.gap, lazy.normal, lazy.lever, lazy.offset_from_plane_body)


@pytest.mark.parametrize("seed", range(3))
def test_the_largest_gap_change_bounds_every_contacts_rate(model, seed) -> None:
    cs = model.geometry.contacts
    rng = np.random.default_rng(300 + seed)
    for pos, rot in _states(model, seed):
        ck = contact_kinematics(cs, pos, rot)
        rows = ck.rows
        for scale in (1e-6, 1e-4, 1e-2):
            step = rng.normal(0.0, scale, rows.shape[1])
            q = step.reshape(-1, 2, 3)
            t_max, r_max = np.sqrt((q * q).sum(axis=2)).max(axis=0)
            bound = ck.largest_gap_change(float(t_max), float(r_max))
            rates = np.abs(rows @ step)
            assert rates.max() <= bound
            # and it is a bound of the right size, not a vacuous one
            assert bound <= 50.0 * rates.max()
