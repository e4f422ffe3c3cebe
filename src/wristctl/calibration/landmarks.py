"""The homing's landmarks: pure maths, and where the statics model puts them.

A landmark seen on the rig and the same landmark in the model give a zero offset
(:func:`offset_from_landmark`); :func:`model_landmarks` finds the model's (M3's
take-up crossing, the capstans' centres), and a :class:`CentringSignal` says what a
capstan is centred on: balanced Iq (:data:`BALANCED_IQ`) or zero palm tilt
(:data:`ZERO_TILT`).  No bus, no clock: the homing loop
(:mod:`wristctl.calibration.zero`) measures, this module predicts.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wristctl.calibration.settings import ZeroSettings
from wristctl.config.motors import MotorsConfig, MotorSpec
from wristctl.errors import CalibrationError, EquilibriumError
from wristctl.kinematics.actuation import ActuationMap
from wristctl.statics import EquilibriumResult, WristModel
from wristctl.statics.rotations import swing_twist

FloatArray = NDArray[np.float64]

# Step of the model's own search for its take-up crossing [m], then bisected.
_MODEL_COARSE_STEP_M = 5e-4
_MODEL_BISECTIONS = 24


@dataclass(frozen=True)
class CentringSignal:
    """What the capstans are centred on (:data:`BALANCED_IQ` or :data:`ZERO_TILT`).

    Attributes
    ----------
    method : str
        Its name in results and on the command line: ``"iq"`` or ``"pose"``.
    label : str
        The signal in messages (``"Iq"``, ``"tilt"``).
    unit : str
        Its unit (``"A"``, ``"rad"``).
    goal : str
        What centring aims at (``"balanced Iq"``, ``"zero tilt"``).
    missed : str
        What was not found when centring fails (``"balance"``, ``"zero tilt"``).
    residual_key, slope_key : str
        The result's JSON keys for the remaining signal and its slope.
    """

    method: str
    label: str
    unit: str
    goal: str
    missed: str
    residual_key: str
    slope_key: str

    def tolerance(self, settings: ZeroSettings) -> float:
        """|signal| below which a capstan counts as centred [A or rad]."""
        raise NotImplementedError

    def model_value(self, probe: Any, joint: FloatArray, j: int, tilt_axis: int) -> float:
        """The model's signal for capstan ``j`` at joint coordinates ``joint``."""
        raise NotImplementedError

    def measured(self, iq: FloatArray, tilt: FloatArray | None, j: int, tilt_axis: int) -> float:
        """The measured signal for capstan ``j`` from averaged Iq [A] and tilt [rad]."""
        raise NotImplementedError


class _BalancedIq(CentringSignal):
    def tolerance(self, settings: ZeroSettings) -> float:
        return settings.balance_tolerance_A

    def model_value(self, probe: Any, joint: FloatArray, j: int, tilt_axis: int) -> float:
        return float(probe.iq(joint)[j])

    def measured(self, iq: FloatArray, tilt: FloatArray | None, j: int, tilt_axis: int) -> float:
        return float(iq[j])


class _ZeroTilt(CentringSignal):
    def tolerance(self, settings: ZeroSettings) -> float:
        return settings.tilt_tolerance_rad

    def model_value(self, probe: Any, joint: FloatArray, j: int, tilt_axis: int) -> float:
        return float(probe.tilt(joint)[tilt_axis])

    def measured(self, iq: FloatArray, tilt: FloatArray | None, j: int, tilt_axis: int) -> float:
        assert tilt is not None
        return float(tilt[tilt_axis])


BALANCED_IQ: CentringSignal = _BalancedIq("iq", "Iq", "A", "balanced Iq", "balance",
                                          "residual_A", "slope_A_per_rad")
"""Centre each capstan where its antagonistic pair is balanced (Iq = 0)."""
ZERO_TILT: CentringSignal = _ZeroTilt("pose", "tilt", "rad", "zero tilt", "zero tilt",
                                      "residual_rad", "slope_rad_per_rad")
"""Centre each capstan where the palm's tilt about its axis is zero (a pose source)."""
_SIGNALS = {s.method: s for s in (BALANCED_IQ, ZERO_TILT)}


def centring_signal(method: str) -> CentringSignal:
    """The :class:`CentringSignal` called ``method`` (``"iq"`` or ``"pose"``).

    Raises
    ------
    ValueError
        Any other name.
    """
    try:
        return _SIGNALS[method]
    except KeyError:
        raise ValueError(f"method must be 'iq' or 'pose', got {method!r}") from None


def offset_from_landmark(measured: float, model_landmark: float, model_zero: float) -> float:
    """Zero offset from one landmark seen on the rig and in the model.

    The tendons are in the same state at the measured landmark and at the model's, so
    the rig's zero lies as far from its landmark as the model's zero from its own.

    Parameters
    ----------
    measured : float
        The landmark on the rig, joint coordinate [rad or m].
    model_landmark : float
        The same landmark in the model's joint coordinates [rad or m].
    model_zero : float
        The model's zero offset (:attr:`ActuationMap.zero`) [rad or m].

    Returns
    -------
    float
        The joint coordinate [rad or m] at which the rig's tendons have their
        configured rest lengths.
    """
    return float(measured - (model_landmark - model_zero))


def interpolate_crossing(x0: float, y0: float, x1: float, y1: float, level: float) -> float:
    """Where the line through ``(x0, y0)`` and ``(x1, y1)`` reaches ``level``.

    Parameters
    ----------
    x0, x1 : float
        Positions [any unit], distinct.
    y0, y1 : float
        Readings there, on opposite sides of (or at) ``level``.
    level : float

    Raises
    ------
    ValueError
        The readings do not bracket ``level`` or the points coincide.
    """
    if not (min(y0, y1) <= level <= max(y0, y1)) or y0 == y1 or x0 == x1:
        raise ValueError(f"({x0}, {y0}) and ({x1}, {y1}) do not bracket the level {level}")
    return float(x0 + (level - y0) * (x1 - x0) / (y1 - y0))


def iq_from_efforts(efforts: Sequence[float], specs: Sequence[MotorSpec],
                    torque_constant_Nm_per_A: float) -> FloatArray:
    """The Iq [A] each drive needs to hold the joint efforts.

    Parameters
    ----------
    efforts : sequence of float
        Per motor [N·m at the capstan, N on the nut] (:meth:`WristPlant.joint_efforts`).
    specs : sequence of MotorSpec
        The motors, same order (gear ratio or lead, sign).
    torque_constant_Nm_per_A : float
        Kt [N·m/A].
    """
    return np.array([float(s.torque_from_effort(float(e)))
                     for s, e in zip(specs, efforts, strict=True)]) / torque_constant_Nm_per_A


@dataclass(frozen=True)
class ModelLandmarks:
    """The landmarks in the statics model, in its joint coordinates.

    Attributes
    ----------
    zero : mapping str -> float
        The model's zero offsets [rad, m] (:attr:`ActuationMap.zero`).
    take_up_m : float
        Screw position [m] at which the predicted |Iq| equals the threshold, capstans
        at the model's zero.
    centre_rad : mapping str -> float
        Per capstan, where the signal (Iq or tilt) is zero, the others at zero.
    slope : mapping str -> float
        Per capstan, the signal's slope there [A/rad or rad/rad].
    tilt_axis : mapping str -> int
        Per capstan, the tilt component it drives (0: rx, 1: ry).
    method : str
        ``"iq"`` or ``"pose"``.
    """

    zero: Mapping[str, float]
    take_up_m: float
    centre_rad: Mapping[str, float]
    slope: Mapping[str, float]
    tilt_axis: Mapping[str, int]
    method: str

    @property
    def signal(self) -> CentringSignal:
        """What the capstans are centred on."""
        return centring_signal(self.method)


class _ModelProbe:
    """Predicted Iq and tilt of the model at motor coordinates, warm-started."""

    def __init__(self, model: WristModel, actuation: ActuationMap,
                 motors: MotorsConfig, kt: float) -> None:
        self.model = model
        self.actuation = actuation
        missing = [n for n in actuation.motor_names if n not in motors.names]
        if missing:
            raise ValueError(f"the model's motors {missing} are not in {motors.source}")
        self.specs = [motors.motor(n) for n in actuation.motor_names]
        self.kt = kt
        self._last: EquilibriumResult | None = None

    def solve(self, joint: FloatArray) -> EquilibriumResult:
        rest = self.actuation.rest_lengths_from_motors(joint)
        self._last = self.model.equilibrium(rest, start=self._last)
        return self._last

    def iq(self, joint: FloatArray) -> FloatArray:
        efforts = -(self.actuation.matrix.T @ self.solve(joint).tendon_tensions)
        return iq_from_efforts(efforts, self.specs, self.kt)

    def tilt(self, joint: FloatArray) -> FloatArray:
        return swing_twist(self.solve(joint).palm_quaternion)[0]


def model_take_up(model: WristModel, actuation: ActuationMap, motors: MotorsConfig,
                  settings: ZeroSettings, capstans: Mapping[str, float] | None = None) -> float:
    """Screw position [m] at which the model's predicted |Iq| falls to the threshold.

    Walks from the model's zero towards slack in 0.5 mm steps (warm-started), then
    bisects the bracketing step to below a nanometre.

    Parameters
    ----------
    model : WristModel
    actuation : ActuationMap
        The model's motor → rest-length map (its ``zero`` is where the walk starts).
    motors : MotorsConfig
        Lead, gear ratio and sign of each motor, for the Iq prediction.
    settings : ZeroSettings
        ``take_up_current_A`` and ``torque_constant_Nm_per_A``.
    capstans : mapping str -> float, optional
        Capstan coordinates [rad] in the model's joint coordinates; its zero when None.

    Returns
    -------
    float
        The crossing, model joint coordinate [m].

    Raises
    ------
    CalibrationError
        The model's |Iq| at its zero is already below the threshold, or does not fall
        below it before the model stops converging (or the carried tendons' rest
        lengths have doubled).
    """
    probe = _ModelProbe(model, actuation, motors, settings.torque_constant_Nm_per_A)
    j = screw_index(actuation)
    name = actuation.motor_names[j]
    joint = actuation.zero.astype(float).copy()
    for n, v in (capstans or {}).items():
        joint[actuation.motor_names.index(n)] = v
    threshold = settings.take_up_current_A

    def excess(d: float) -> float:
        joint[j] = d
        return abs(float(probe.iq(joint)[j])) - threshold

    hi = float(actuation.zero[j])
    f_hi = excess(hi)
    if f_hi <= 0.0:
        raise CalibrationError(
            f"{name}: the model's |Iq| at its zero is {f_hi + threshold:.4g} A, not above "
            f"take_up_current_A = {threshold} A: the threshold must lie below the neutral load")
    lo = hi
    # The model's own range, not the rig's travel: no further than the travel that
    # doubles the carried tendons' rest lengths.
    carried = actuation.matrix[:, j] < 0.0
    rest = actuation.rest_lengths_from_motors(actuation.zero)
    reach = float(np.min(rest[carried] / -actuation.matrix[carried, j]))
    bottom = hi - reach
    try:
        while True:
            lo = max(hi - _MODEL_COARSE_STEP_M, bottom)
            if excess(lo) <= 0.0:
                break
            if lo <= bottom:
                raise CalibrationError(
                    f"{name}: the model's |Iq| stays above take_up_current_A = {threshold} A "
                    f"over {reach:.4g} m below its zero (the tendons' rest lengths doubled)")
            hi = lo
        for _ in range(_MODEL_BISECTIONS):
            mid = 0.5 * (lo + hi)
            if excess(mid) > 0.0:
                hi = mid
            else:
                lo = mid
    except EquilibriumError as exc:
        raise CalibrationError(
            f"{name}: the model found no equilibrium near {joint[j]:.6g} m while looking for "
            f"its take-up point (|Iq| = {threshold} A): {exc}") from exc
    return 0.5 * (lo + hi)


def model_landmarks(model: WristModel, actuation: ActuationMap, motors: MotorsConfig,
                    settings: ZeroSettings, method: str) -> ModelLandmarks:
    """Every landmark homing needs, computed in the model before anything moves.

    Parameters
    ----------
    model, actuation, motors, settings
        As for :func:`model_take_up`.
    method : str
        ``"iq"`` (balance) or ``"pose"`` (zero tilt) for the capstans.

    Raises
    ------
    CalibrationError
        The model has no take-up point, or a capstan does not move its signal.
    ValueError
        An unknown method, or a mechanism without exactly one screw.
    """
    sig = centring_signal(method)
    probe = _ModelProbe(model, actuation, motors, settings.torque_constant_Nm_per_A)
    zero = actuation.zero.astype(float)
    h = settings.step_rad
    centre, slope, axis = {}, {}, {}
    for j, (name, kind) in enumerate(zip(actuation.motor_names, actuation.motor_kinds,
                                         strict=True)):
        if kind != "capstan":
            continue
        joint = zero.copy()
        tilt0 = probe.tilt(joint)
        joint[j] += h
        axis[name] = int(np.argmax(np.abs(probe.tilt(joint) - tilt0)))

        def signal(theta: float, j: int = j, a: int = axis[name]) -> float:
            m = zero.copy()
            m[j] = theta
            return sig.model_value(probe, m, j, a)

        x0, x1 = float(zero[j]), float(zero[j]) + h
        f0, f1 = signal(x0), signal(x1)
        for _ in range(8):  # secant on a smooth, nearly linear signal
            if f1 == f0:
                raise CalibrationError(
                    f"{name}: the model's {sig.label} does not change with the "
                    f"capstan angle near {x1:.6g} rad")
            x2 = x1 - f1 * (x1 - x0) / (f1 - f0)
            x0, f0 = x1, f1
            x1, f1 = x2, signal(x2)
            if abs(x1 - x0) < 1e-10:
                break
        fa, fb = signal(x1 - 0.5 * h), signal(x1 + 0.5 * h)
        centre[name], slope[name] = x1, (fb - fa) / h
    take_up = model_take_up(model, actuation, motors, settings)
    zero_map = dict(zip(actuation.motor_names, zero.tolist(), strict=True))
    return ModelLandmarks(zero_map, take_up, centre, slope, axis, method)


def screw_index(actuation: ActuationMap) -> int:
    """Index of the one screw motor (M3) in ``actuation``'s motor order."""
    screws = [j for j, k in enumerate(actuation.motor_kinds) if k == "screw"]
    if len(screws) != 1:
        raise ValueError(f"homing needs exactly one screw motor, the model has {len(screws)}")
    return screws[0]
