"""The plan before motion: the cone reference of eq. 9 and the plan check."""

from __future__ import annotations

import numpy as np
import pytest

from wristctl.control.plan import SafetyLimits, build_segments, check_plan, cone_reference
from wristctl.control.predictor import StaticsPredictor
from wristctl.control.settings import load_controller_settings
from wristctl.errors import UnreachableTarget
from wristctl.kinematics import ActuationMap
from wristctl.scenes import load_scene
from wristctl.statics import WristModel


@pytest.fixture(scope="module")
def model() -> WristModel:
    return WristModel.from_config()


@pytest.fixture(scope="module")
def amap(model) -> ActuationMap:
    return ActuationMap.from_config(model.config)


def test_cone_reference_is_the_papers_eq9_through_the_capstans(model, amap) -> None:
    scene = load_scene("cone")
    pat = scene.pattern
    r = model.config.transmission.capstan_radius_m
    w = 2 * np.pi / pat.period_s
    for t in np.linspace(0, pat.period_s, 7):
        p, v = cone_reference(pat, r, t)
        u = amap.rest_lengths_from_motors(p)
        qn, A = 0.030, pat.amplitude_m
        expected = [qn + A * np.sin(w * t + 2 * np.pi * i / 4) for i in (1, 2, 3, 4)]
        assert np.allclose(u, expected, atol=1e-12)
        h = 1e-6
        fd = (cone_reference(pat, r, t + h)[0] - cone_reference(pat, r, t - h)[0]) / (2 * h)
        assert np.allclose(v, fd, atol=1e-6)


def test_plan_check_rejects_a_tension_limit_before_motion(model, amap) -> None:
    scene = load_scene("stiffen")
    s = load_controller_settings()
    segs = build_segments(scene)
    pred = StaticsPredictor(model, amap, s.tension_model_radius_m)
    ranges = np.array([[-1.75, 1.75], [-1.75, 1.75], [-0.006, 0.012]])
    check = check_plan(segs, scene, np.zeros(3), s.motor_limits, s.motor_limits,
                       s.synchronization, lambda x: x, pred, ranges,
                       SafetyLimits(0.2, 60.0, 0.003, 0.010))
    assert check.max_tension_N > check.min_tension_N > 0.2
    assert check.duration_s > sum(w.dwell_s for w in scene.waypoints)
    with pytest.raises(UnreachableTarget, match="tendon tension") as info:
        check_plan(segs, scene, np.zeros(3), s.motor_limits, s.motor_limits,
                   s.synchronization, lambda x: x, pred, ranges,
                   SafetyLimits(0.2, 5.0, 0.003, 0.010))
    assert info.value.constraint == "tendon tension"
    with pytest.raises(UnreachableTarget, match="motor range M3"):
        check_plan(segs, scene, np.zeros(3), s.motor_limits, s.motor_limits,
                   s.synchronization, lambda x: x, pred,
                   np.array([[-1, 1], [-1, 1], [-0.006, 0.005]]),
                   SafetyLimits(0.2, 60.0, 0.003, 0.010))
