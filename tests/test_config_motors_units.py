"""Joint units ↔ motor turns (the ``MotorSpec`` methods): the documented formulas, signs
and offsets."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from wristctl.config.motors import load_motors_config

CFG = load_motors_config()
M1, M2, M3 = CFG.motors


def test_capstan_one_radian_is_one_over_two_pi_turns_times_gear():
    assert M1.turns_from_joint(2 * math.pi) == pytest.approx(1.0)
    geared = dataclasses.replace(M1, gear_ratio=9.0, sign=-1, zero_offset_turns=0.25)
    # turns = sign · gear · θ / 2π + offset
    assert geared.turns_from_joint(math.pi) == pytest.approx(-4.5 + 0.25)
    assert geared.joint_from_turns(-4.25) == pytest.approx(math.pi)
    assert geared.turns_s_from_joint_velocity(2 * math.pi) == pytest.approx(-9.0)


def test_screw_one_lead_of_travel_is_one_turn():
    assert M3.turns_from_joint(0.002) == pytest.approx(1.0)
    assert M3.turns_from_joint(0.012) == pytest.approx(6.0)
    assert M3.joint_velocity_from_turns_s(10.0) == pytest.approx(0.02)
    # 100 N on the nut with a 2 mm lead needs 100 · 0.002 / 2π N·m at the motor.
    assert M3.torque_from_effort(100.0) == pytest.approx(0.2 / (2 * math.pi))


def test_power_is_conserved_and_arrays_work():
    for m in (M1, M3, dataclasses.replace(M1, gear_ratio=6.0, sign=-1)):
        effort, vel = 3.0, 0.4
        tau = m.torque_from_effort(effort)
        omega = 2 * math.pi * m.turns_s_from_joint_velocity(vel)
        assert tau * omega == pytest.approx(effort * vel)
    out = M3.turns_from_joint(np.array([0.0, 0.002, -0.004]))
    np.testing.assert_allclose(out, [0.0, 1.0, -2.0])


@given(
    st.floats(-10, 10, allow_nan=False),
    st.sampled_from([-1, 1]),
    st.floats(0.1, 50, allow_nan=False),
    st.floats(-5, 5, allow_nan=False),
)
def test_round_trips(joint, sign, gear, offset):
    for base in (M1, M3):
        key = "gear_ratio" if base.transmission == "capstan" else "lead_m_per_rev"
        ratio = gear if key == "gear_ratio" else gear / 1000.0
        m = dataclasses.replace(base, sign=sign, zero_offset_turns=offset, **{key: ratio})
        turns = m.turns_from_joint(joint)
        assert m.joint_from_turns(turns) == pytest.approx(joint, abs=1e-9)
        v = m.turns_s_from_joint_velocity(joint)
        assert m.joint_velocity_from_turns_s(v) == pytest.approx(joint, abs=1e-9)
        t = m.torque_from_effort(joint)
        assert m.effort_from_torque(t) == pytest.approx(joint, abs=1e-9)
