"""Homing (``calibrate zero``) on the virtual wrist, whose true zero offsets differ.

The plant overlay gives the virtual wrist zero offsets the model does not know
(M1 +0.05 rad, M2 −0.035 rad, M3 +0.5 mm); homing must recover them from Iq (and the
pose).  Everything runs on a SimClock: about 15 s of simulated homing in ~2 s.

Tolerances (measured with the built-in settings, settle_s = 0.3 s):

* capstans: 0.1° (the brief); measured errors are below 1e-5 rad with either method,
  because the landmark is symmetric and both signals are smooth.
* M3: 2 µm; measured 0.24 µm.  The residual is the Iq integrator still settling
  (settle_s = 0.15 s gives 12 µm, 0.4 s gives 0.01 µm); 2 µm of nut travel is 4 µm of
  tendon, 0.08 N of tension, far below what the controller can tell apart.
"""

from __future__ import annotations

import dataclasses
import json
import math
import signal
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from conftest import StallingClock
from wristctl.calibration.landmarks import (
    BALANCED_IQ,
    ZERO_TILT,
    centring_signal,
    interpolate_crossing,
    model_landmarks,
    model_take_up,
    offset_from_landmark,
)
from wristctl.calibration.settings import ZeroSettings, load_zero_settings
from wristctl.calibration.zero import open_homing, zero_session
from wristctl.canbus.odrive import AxisState, Command, ProcedureResult
from wristctl.canbus.odrive.commands import decode_set_input_pos
from wristctl.config.motors import load_motors_config
from wristctl.config.wrist import load_wrist_config
from wristctl.errors import CalibrationError, ConfigError, Interrupted
from wristctl.interrupts import StopFlag
from wristctl.kinematics import ActuationMap
from wristctl.paths import default_config_file
from wristctl.statics import WristModel
from wristctl.testing.canlog import frames

TRUE = {"M1": 0.05, "M2": -0.035, "M3": 0.0005}
CAPSTAN_TOL_RAD = math.radians(0.1)
M3_TOL_M = 2e-6


def _write(path: Path, data: Any) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def _plant(tmp_path: Path, gain: float = 1.0, tendon_stiffness: float | None = None,
           spring_stiffness: float | None = None, offsets: dict[str, float] = TRUE) -> Path:
    data: dict[str, Any] = {"transmission": {"corrections": {
        "M1": {"gain": gain, "zero_offset_rad": offsets["M1"]},
        "M2": {"gain": gain, "zero_offset_rad": offsets["M2"]},
        "M3": {"gain": gain, "zero_offset_m": offsets["M3"]},
    }}}
    elements = []
    if tendon_stiffness is not None:
        elements += [{"name": f"q{i}", "stiffness_N_per_m": tendon_stiffness} for i in range(1, 5)]
    if spring_stiffness is not None:
        elements += [{"name": f"q{i}", "stiffness_N_per_m": spring_stiffness}
                     for i in range(5, 21)]
    if elements:
        data["elements"] = elements
    return _write(tmp_path / f"plant-{gain}-{tendon_stiffness}-{spring_stiffness}.yaml", data)


class Wrist:
    """Keeps the virtual wrist a session built, to inspect it afterwards."""

    def __init__(self, fault: Any = None) -> None:
        self.wrist: Any = None
        self.fault = fault

    def __call__(self, wrist: Any) -> None:
        self.wrist = wrist
        if self.fault is not None:
            self.fault(wrist)

    def assert_stopped(self, *, except_: str | None = None) -> None:
        """Every drive disabled on request (IDLE, not disarmed by a watchdog)."""
        for name, drive in self.wrist.drives.items():
            assert drive.state is AxisState.IDLE, name
            if name != except_:
                assert drive.counters.watchdog_trips == 0, name
                assert drive.procedure_result is ProcedureResult.SUCCESS, name


def _errors(offsets: dict[str, float]) -> dict[str, float]:
    return {n: offsets[n] - TRUE[n] for n in TRUE}


# ---------------------------------------------------------------------- pure maths

def test_interpolate_crossing_and_offset() -> None:
    assert interpolate_crossing(0.0, 1.0, 2.0, 3.0, 2.5) == pytest.approx(1.5)
    assert interpolate_crossing(2.0, 3.0, 0.0, 1.0, 1.0) == pytest.approx(0.0)
    with pytest.raises(ValueError, match="do not bracket"):
        interpolate_crossing(0.0, 1.0, 1.0, 2.0, 3.0)
    # The rig's landmark 1 mm above the model's, whose zero is at 0.2 mm.
    assert offset_from_landmark(-0.007, -0.008, 0.0002) == pytest.approx(0.0012)


def test_model_landmarks_nominal() -> None:
    config = load_wrist_config()
    model = WristModel.from_wrist_config(config)
    actuation = ActuationMap.from_config(config)
    motors = load_motors_config()
    settings = load_zero_settings()
    for method in ("iq", "pose"):
        lm = model_landmarks(model, actuation, motors, settings, method)
        # The mechanism is symmetric: both capstans centre at their zero, rising.
        assert lm.centre_rad["M1"] == pytest.approx(0.0, abs=1e-9)
        assert lm.centre_rad["M2"] == pytest.approx(0.0, abs=1e-9)
        assert lm.slope["M1"] > 0.0 and lm.slope["M2"] > 0.0
        assert lm.tilt_axis == {"M1": 0, "M2": 1}
    # The take-up point: predicted |Iq| equals the threshold there.
    d = lm.take_up_m
    # Below neutral (slacker tendons draw less current) and inside the screw's range.
    m3 = next(m for m in motors.motors if m.name == "M3")
    assert m3.position_min < d < 0.0
    rest = actuation.rest_lengths_from_motors([0.0, 0.0, d])
    tensions = model.equilibrium(rest).tendon_tensions
    force = 2.0 * tensions.sum()  # pulley ratio 2 on the nut
    iq = force * 0.002 / (2.0 * math.pi) / settings.torque_constant_Nm_per_A
    assert iq == pytest.approx(settings.take_up_current_A, rel=1e-6)


# ---------------------------------------------------------------------- homing

def _zero(keep: Any, **kwargs: Any) -> Any:
    """Home on the virtual wrist, handing it to ``keep`` before the first frame."""
    with open_homing(**kwargs) as homing:
        keep(homing.rig.wrist)
        return homing.run()


def test_zero_with_pose(tmp_path: Path) -> None:
    texts: list[str] = []
    keep = Wrist()
    result = _zero(keep, plant=[_plant(tmp_path)], use_pose=True, progress=texts.append,
                          record_dir=tmp_path / "rec")
    err = _errors(result.offsets)
    assert abs(err["M1"]) < CAPSTAN_TOL_RAD and abs(err["M2"]) < CAPSTAN_TOL_RAD
    assert abs(err["M3"]) < M3_TOL_M
    assert {c.method for c in result.centres.values()} == {"pose"}
    # No friction: the secant centres within the tolerance, no band is measured.
    assert all(c.friction_band_rad is None for c in result.centres.values())
    assert result.final_tilt_rad is not None
    assert np.max(np.abs(result.final_tilt_rad)) < load_zero_settings().tilt_tolerance_rad
    # The take-up reading brackets the threshold, and the search stayed bounded.
    t = result.take_up
    assert t.below_A < t.current_threshold_A <= t.above_A
    assert t.below_m < t.position_m <= t.above_m
    assert max(result.max_abs_iq_A.values()) < load_zero_settings().max_current_A
    assert any("M3" in s for s in texts) and any("tilt" in s for s in texts)
    keep.assert_stopped()
    # The true joint positions at the end are the offsets found (the wrist rests there).
    true_joint = keep.wrist.joint_positions()
    assert true_joint["M3"] == pytest.approx(TRUE["M3"], abs=M3_TOL_M)
    # Outputs: JSON on disk, and an overlay that loads into wrist.yaml.
    doc = json.loads((tmp_path / "rec" / "zero.json").read_text())
    assert doc["offsets"]["M3"]["zero_offset_m"] == pytest.approx(result.offsets["M3"])
    assert (tmp_path / "rec" / "can.asc").stat().st_size > 0
    overlay = _write(tmp_path / "zero.yaml", result.overlay())
    loaded = load_wrist_config(None, (overlay,)).transmission
    assert dict(loaded.zero_offsets) == pytest.approx(result.offsets)
    assert dict(loaded.gains) == {"M1": 1.0, "M2": 1.0, "M3": 1.0}


def test_zero_by_iq_balance_from_a_wrong_prior(tmp_path: Path) -> None:
    """No pose source; the model's prior offsets are wrong and must not matter."""
    prior = _write(tmp_path / "prior.yaml", {"transmission": {"corrections": {
        "M1": {"zero_offset_rad": 0.02}, "M3": {"zero_offset_m": 0.001}}}})
    result = zero_session(plant=[_plant(tmp_path)], calibration=[prior], use_pose=False)
    err = _errors(result.offsets)
    assert abs(err["M1"]) < CAPSTAN_TOL_RAD and abs(err["M2"]) < CAPSTAN_TOL_RAD
    assert abs(err["M3"]) < M3_TOL_M
    assert {c.method for c in result.centres.values()} == {"iq"}
    tol = load_zero_settings().balance_tolerance_A
    assert all(abs(c.residual) < tol for c in result.centres.values())
    assert result.final_tilt_rad is None


def test_gain_and_stiffness_move_the_take_up_as_the_statics_predict(tmp_path: Path) -> None:
    """A plant with 15 % lower gains and other stiffnesses than the nominal model.

    The capstan landmarks are symmetric, so they stay exact.  The M3 landmark is a
    current, which the gain turns into a different tension and travel: the offset
    error is what the plant's own statics put between its crossing and its zero
    (the default wrist.yaml with tendons −20 %; −1.28 mm on a stiffer mechanism, 20 kN/m
    tendons, whose take-up lay 8 mm below neutral).  The test
    holds the measurement to that prediction within 1.5 times the nominal case's 2 µm.
    """
    nominal = load_wrist_config()
    k_tendon = next(e for e in nominal.elements if e.name == "q1").stiffness_N_per_m
    plant = _plant(tmp_path, gain=0.85, tendon_stiffness=0.8 * k_tendon,
                   spring_stiffness=880.0)
    result = zero_session(plant=[plant], use_pose=True)
    err = _errors(result.offsets)
    assert abs(err["M1"]) < CAPSTAN_TOL_RAD and abs(err["M2"]) < CAPSTAN_TOL_RAD

    settings = load_zero_settings()
    motors = load_motors_config()
    plant_config = load_wrist_config(None, (plant,))
    plant_model = WristModel.from_wrist_config(plant_config)
    plant_map = ActuationMap.from_config(plant_config)
    held = {n: result.start[n] for n in ("M1", "M2")}
    d_plant = model_take_up(plant_model, plant_map, motors, settings, held)
    d_model = model_take_up(WristModel.from_wrist_config(nominal),
                            ActuationMap.from_config(nominal), motors, settings)
    predicted = d_plant - d_model - TRUE["M3"]
    # The crossing is interpolated between 0.1 mm steps of |Iq|, which curves there:
    # 2.2 µm from the prediction on the default with tendons −20 % (1.5 × the nominal
    # case's bound).
    assert err["M3"] == pytest.approx(predicted, abs=1.5 * M3_TOL_M)
    # The gain and the stiffness move the take-up measurably (the test can fail).
    assert abs(predicted) > 50 * M3_TOL_M


# ---------------------------------------------------------------------- aborts

def _settings(**changes: Any) -> ZeroSettings:
    return dataclasses.replace(load_zero_settings(), **changes)


def test_no_take_up_within_max_travel(tmp_path: Path) -> None:
    keep = Wrist()
    with pytest.raises(CalibrationError, match=r"M3: .*max_travel_m = 0\.001 m") as info:
        _zero(keep, plant=[_plant(tmp_path)], use_pose=False,
                     settings=_settings(max_travel_m=0.001))
    assert "never went slack" in str(info.value)
    keep.assert_stopped()
    # The search stopped at the end of its window.
    assert keep.wrist.joint_positions()["M3"] == pytest.approx(-0.001, abs=5e-5)


def test_current_limit(tmp_path: Path) -> None:
    keep = Wrist()
    # The screw carries less than 0.1 A at neutral (0.084 A in wrist.yaml, less on the
    # offset plant): a 0.05 A limit trips at once.
    with pytest.raises(CalibrationError, match=r"M3: \|Iq\| = 0\.0[67]\d+ A exceeds max_current_A"
                                               r" = 0\.05 A"):
        _zero(keep, plant=[_plant(tmp_path)], use_pose=False,
              settings=_settings(max_current_A=0.05))
    keep.assert_stopped()


def test_drive_error_stops_the_others(tmp_path: Path) -> None:
    keep = Wrist(lambda w: w.clock.call_at(1.0, lambda: w.raise_error("M2")))
    with pytest.raises(CalibrationError, match=r"M2: drive fault during M3 back-off: DRV_FAULT"):
        _zero(keep, plant=[_plant(tmp_path)], use_pose=False)
    keep.assert_stopped(except_="M2")
    assert keep.wrist.drive("M2").procedure_result is ProcedureResult.DISARMED


def test_silent_drive_stops_the_others(tmp_path: Path) -> None:
    keep = Wrist(lambda w: w.clock.call_at(1.0, lambda: w.silence("M1")))
    with pytest.raises(CalibrationError, match=r"M1: position feedback stale during M3 back-off"):
        _zero(keep, plant=[_plant(tmp_path)], use_pose=True)
    # M1 is cut off the bus: its own watchdog disarms it; the others were disabled.
    keep.assert_stopped(except_="M1")
    assert keep.wrist.drive("M1").counters.watchdog_trips == 1


def _setpoints(directory: Path, motor: str, after_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Times [s] and joint setpoints of one motor's Set_Input_Pos frames in the homing's
    CAN log, from ``after_s`` on."""
    spec = load_motors_config().motor(motor)
    t, sp = [], []
    for msg in frames(directory):
        if (not msg.is_rx and msg.arbitration_id == (spec.node_id << 5 | Command.SET_INPUT_POS)
                and msg.timestamp >= after_s):
            t.append(msg.timestamp)
            sp.append(spec.joint_from_turns(decode_set_input_pos(msg).position_rev))
    return np.array(t), np.array(sp)


def test_a_stop_during_a_ramp_brakes_within_the_stop_limits(tmp_path: Path) -> None:
    """The controller's controlled stop: a stop request while M3 ramps at ``speed_m_s``
    brakes it to rest within ``stop_acceleration_m_s2`` (a hold would drop the speed to
    zero in one cycle, 0.2 m/s² at 100 Hz), then holds and disables."""
    stop, at_s = StopFlag(), 1.0
    keep = Wrist(lambda w: w.clock.call_at(at_s, lambda: stop(signal.SIGTERM)))
    with pytest.raises(Interrupted, match="SIGTERM during M3 back-off"):
        _zero(keep, plant=[_plant(tmp_path)], use_pose=False, stop=stop,
              record_dir=tmp_path / "rec")
    keep.assert_stopped()
    s = load_zero_settings()
    t, sp = _setpoints(tmp_path / "rec", "M3", at_s - 0.05)
    v = np.diff(sp) / np.diff(t)
    a = np.diff(v) / np.diff(t)[1:]
    assert abs(v[0]) == pytest.approx(s.speed_m_s, rel=0.01)  # it was ramping
    assert np.max(np.abs(a)) <= s.stop_acceleration_m_s2 * 1.01
    braking = np.count_nonzero((np.abs(v) > 1e-9) & (np.abs(v) < 0.99 * s.speed_m_s))
    assert braking >= 3  # over several cycles, not one
    resting = t[1:][np.abs(v) <= 1e-9]
    assert resting[-1] - resting[0] >= s.hold_s - 1.5 / s.rate_hz  # then the hold


@pytest.mark.parametrize("stall_s", [0.035, 0.15])
def test_homing_keeps_the_controllers_timing_rules(tmp_path: Path, stall_s: float) -> None:
    """A stall skips the cycles it missed (no burst of late setpoints); one longer than
    ``max_stall_s`` ends the homing in a controlled stop naming it."""
    clock = StallingClock(at_s=1.0, stall_s=stall_s)
    keep = Wrist()
    settings = _settings()
    if stall_s > settings.max_stall_s:
        with pytest.raises(CalibrationError, match=r"stalled for 15\d\.\d ms, more than "
                                                   r"max_stall_s = 100 ms during M3 back-off"):
            _zero(keep, plant=[_plant(tmp_path)], use_pose=False, clock=clock,
                  record_dir=tmp_path / "rec")
        keep.assert_stopped()
        return
    result = _zero(keep, plant=[_plant(tmp_path)], use_pose=False, clock=clock,
                   record_dir=tmp_path / "rec")
    timing = result.timing
    assert timing is not None and timing["stalls"] == 1
    assert timing["skipped_cycles"] == int(stall_s * settings.rate_hz)
    t, _ = _setpoints(tmp_path / "rec", "M3", 0.0)
    assert np.min(np.diff(t)) >= 0.5 / settings.rate_hz  # no catch-up burst
    assert max(abs(e) for e in _errors(result.offsets).values()) < CAPSTAN_TOL_RAD


# ---------------------------------------------------------------------- settings

def _builtin() -> dict[str, Any]:
    return yaml.safe_load(default_config_file("calibration.yaml").read_text(encoding="utf-8"))


def test_builtin_settings() -> None:
    s = load_zero_settings()
    assert s.take_up_current_A < s.max_current_A
    assert s.travel("screw") == s.max_travel_m and s.speed("capstan") == s.speed_rad_s
    assert s.source.endswith("calibration.yaml")


def test_other_sections_are_not_read(tmp_path: Path) -> None:
    data = {"zero": _builtin()["zero"], "sweep": "anything", "fit": [1, 2]}
    assert load_zero_settings(_write(tmp_path / "c.yaml", data)).rate_hz > 0.0


@pytest.mark.parametrize(("change", "key", "problem"), [
    ({"rate_hz": None}, "zero", r"missing required key\(s\) \['rate_hz'\]"),
    ({"speed": 1.0}, "zero.speed", "unknown key"),
    ({"max_current_A": "6"}, "zero.max_current_A", "expected a number"),
    ({"settle_s": -0.1}, "zero.settle_s", "must be > 0"),
    ({"max_travel_m": 0.0}, "zero.max_travel_m", "must be > 0"),
    ({"hold_s": -1.0}, "zero.hold_s", "must be >= 0"),
    ({"stop_acceleration_m_s2": 0.0}, "zero.stop_acceleration_m_s2", "must be > 0"),
    ({"max_consecutive_misses": 0}, "zero.max_consecutive_misses", ">= 1"),
    ({"max_centring_steps": 0}, "zero.max_centring_steps", "must be >= 1"),
    ({"max_centring_steps": 2.5}, "zero.max_centring_steps", "expected an integer"),
    ({"take_up_current_A": 7.0}, "zero.take_up_current_A", "below max_current_A"),
])
def test_bad_settings(tmp_path: Path, change: dict[str, Any], key: str, problem: str) -> None:
    data = _builtin()
    for k, v in change.items():
        if v is None:
            del data["zero"][k]
        else:
            data["zero"][k] = v
    path = _write(tmp_path / "calibration.yaml", data)
    with pytest.raises(ConfigError, match=problem) as info:
        load_zero_settings(path)
    assert info.value.source == str(path)
    assert info.value.key == key


def test_missing_zero_section(tmp_path: Path) -> None:
    path = _write(tmp_path / "c.yaml", {"sweep": {}})
    with pytest.raises(ConfigError, match=r"missing required key\(s\) \['zero'\]"):
        load_zero_settings(path)


def test_the_centring_signal_is_one_of_two_named_cases() -> None:
    assert centring_signal("iq") is BALANCED_IQ and centring_signal("pose") is ZERO_TILT
    s = load_zero_settings()
    assert BALANCED_IQ.tolerance(s) == s.balance_tolerance_A
    assert ZERO_TILT.tolerance(s) == s.tilt_tolerance_rad
    assert BALANCED_IQ.measured(np.array([0.1, -0.2, 0.3]), None, 1, 0) == -0.2
    assert ZERO_TILT.measured(np.zeros(3), np.array([0.01, 0.02]), 0, 1) == 0.02
    with pytest.raises(ValueError, match="method must be 'iq' or 'pose'"):
        centring_signal("tilt")

