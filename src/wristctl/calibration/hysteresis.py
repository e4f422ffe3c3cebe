"""The effective friction band: the part of a fit's residual that depends on direction.

The statics model is path-independent; a rig whose tendons stick in their guides is
not: at the same motor positions the palm tilts less after an approach from below
than from above.  After a fit, :func:`friction_band` splits each capstan's tilt
residual at the sweep's dwells by the direction that capstan last moved from
(``s = ±1``) and fits ``r = c − b·s`` (``r`` = measured − model): ``b`` [deg] is the
half-width of the effective hysteresis band about that capstan's tilt axis, positive
when the palm lags its motor, and the share of the residual's
variance it explains says how much of what the fit left over is friction.

A sweep that approaches every point from both sides is needed to tell a band from a
gain error; the snake grid of ``calibrate sweep`` reverses direction every row for
M2 and every level for M1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wristctl.calibration.dwells import Dwells
from wristctl.config.wrist import WristConfig, mounted
from wristctl.errors import CalibrationError
from wristctl.kinematics.actuation import ActuationMap
from wristctl.observations import model_prediction, tilts_deg
from wristctl.statics import WristModel

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class FrictionBand:
    """Direction-dependent residual of one capstan's tilt axis.

    Attributes
    ----------
    motor : str
    half_width_deg : float
        ``b``: how far the tilt falls behind after an approach, either way [deg]
        (> 0: the palm lags its motor, as friction makes it).
    half_width_std_deg : float
        Its standard uncertainty [deg].
    explained : float
        Share of the residual variance about this axis that ``c + b·s`` removes [0, 1].
    residual_rms_deg, remaining_rms_deg : float
        RMS of the residual about the axis before and after removing the band [deg].
    dwells : int
        Dwells with a known approach direction.
    """

    motor: str
    half_width_deg: float
    half_width_std_deg: float
    explained: float
    residual_rms_deg: float
    remaining_rms_deg: float
    dwells: int


def approach_signs(motors: FloatArray, tolerance: float) -> FloatArray:
    """Per dwell and motor: +1 if it last arrived moving up, −1 down, 0 unknown yet."""
    motors = np.asarray(motors, dtype=float)
    out = np.zeros_like(motors)
    last = np.zeros(motors.shape[1])
    for i in range(1, len(motors)):
        step = motors[i] - motors[i - 1]
        moved = np.abs(step) > tolerance
        last = np.where(moved, np.sign(step), last)
        out[i] = last
    return out


def friction_band(dwells: Dwells, config: WristConfig, motor_tolerance_rad: float = 1e-3
                  ) -> list[FrictionBand]:
    """The effective friction band of M1 (tilt about x) and M2 (about y).

    Parameters
    ----------
    dwells : Dwells
        One recording's dwells, in the order they were visited.
    config : WristConfig
        The fitted model (``wrist.yaml`` plus the calibration overlay).
    motor_tolerance_rad : float
        A capstan that moved less than this between dwells did not change direction.
    """
    cfg = mounted(config, gravity_m_s2=tuple(dwells.gravity_m_s2), load=dwells.load,
                  label="dwells mount")
    model = WristModel.from_wrist_config(cfg)
    amap = ActuationMap.from_config(cfg)
    _pos, quat = model_prediction(model, amap, dwells.motors)
    residual = tilts_deg(np.asarray(dwells.quaternion_wxyz)) - tilts_deg(quat)
    signs = approach_signs(dwells.motors, motor_tolerance_rad)
    out = []
    for j, axis in ((0, 0), (1, 1)):
        s = signs[:, j]
        r = residual[:, axis]
        ok = (s != 0.0) & np.isfinite(r)
        a = np.column_stack([np.ones(ok.sum()), s[ok]])
        coef, *_ = np.linalg.lstsq(a, r[ok], rcond=None)
        left = r[ok] - a @ coef
        dof = max(1, int(ok.sum()) - 2)
        sigma2 = float(left @ left) / dof
        cov = sigma2 * np.linalg.inv(a.T @ a)
        before = r[ok] - r[ok].mean()
        explained = 1.0 - float(left @ left) / float(before @ before) if before.any() else 0.0
        out.append(FrictionBand(amap.motor_names[j], -float(coef[1]),
                                float(np.sqrt(cov[1, 1])), explained,
                                float(np.sqrt(np.mean(r[ok] ** 2))),
                                float(np.sqrt(np.mean(left ** 2))), int(ok.sum())))
    return out


class BandSearch:
    """Homing's measurement of one capstan's friction band about its centring signal.

    Where friction holds the palm, the signal (tilt or Iq) stays put while the capstan
    turns back through the band, so a secant that has bracketed the zero cannot narrow
    the bracket: each end was read on a different branch of the hysteresis loop.  This
    search instead crosses the zero once in each direction, in moves of ``step_rad``:
    moving in direction ``d``, the first reading whose signal has the sign of
    ``d · slope`` lies on the sliding branch (the palm moved), and that branch's zero is
    ``x − f / slope``.  The two branches' zeros bound the band; homing takes its
    middle as the landmark.

    Parameters
    ----------
    slope : float
        The signal's slope about the landmark (the model's) [A/rad or rad/rad], not 0.
    step_rad : float
        Capstan move between readings [rad], > 0.
    signal : float
        The signal where the search starts [A or rad]: the first direction is the one
        that drives it towards zero.

    Attributes
    ----------
    crossings : dict int -> float
        Per approach direction (+1: angle increasing, −1: decreasing), where the
        signal crossed zero [rad].
    """

    def __init__(self, slope: float, step_rad: float, signal: float) -> None:
        if slope == 0.0 or not step_rad > 0.0:
            raise ValueError(f"slope must be non-zero and step_rad > 0, got {slope}, "
                             f"{step_rad}")
        self.slope = float(slope)
        self.step_rad = float(step_rad)
        self.direction = -1 if signal * slope > 0.0 else 1
        self.crossings: dict[int, float] = {}

    @property
    def done(self) -> bool:
        """Both directions have crossed the zero."""
        return len(self.crossings) == 2

    @property
    def centre_rad(self) -> float:
        """The middle of the band [rad] (both crossings found)."""
        return 0.5 * (self.crossings[1] + self.crossings[-1])

    @property
    def width_rad(self) -> float:
        """The band's full width in capstan angle [rad]: increasing minus decreasing
        crossing (> 0 when the palm lags its motor, as friction makes it)."""
        return self.crossings[1] - self.crossings[-1]

    def next(self, position_rad: float, signal: float) -> float:
        """Record a settled reading; the angle to move to next [rad].

        Parameters
        ----------
        position_rad : float
            Measured capstan angle [rad].
        signal : float
            Measured signal there [A or rad].

        Returns
        -------
        float
            One step further in the current direction, or, once both crossings are
            known, the band's middle.
        """
        d = self.direction
        if not self.done and signal * d * self.slope > 0.0:
            self.crossings[d] = position_rad - signal / self.slope
            self.direction = -d
        if self.done:
            return self.centre_rad
        return position_rad + self.direction * self.step_rad

    def report(self, motor: str, label: str, unit: str, max_width_rad: float) -> str:
        """The progress line of a measured band (both crossings found).

        Raises
        ------
        CalibrationError
            The band is wider than ``max_width_rad`` (``zero.max_friction_band_rad``).
        """
        width = self.width_rad
        text = (f"{motor}: friction band {width:.4g} rad ({math.degrees(width):.3f} deg of "
                f"capstan, {abs(width * self.slope):.3g} {unit} of {label}); centred on its "
                f"middle {self.centre_rad:.6g} rad")
        if abs(width) > max_width_rad:
            raise CalibrationError(f"{text}: wider than max_friction_band_rad = "
                                   f"{max_width_rad} rad")
        return text
