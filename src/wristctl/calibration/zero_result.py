"""What homing (:mod:`wristctl.calibration.zero`) finds: the landmarks and each motor's
zero offset, and their JSON document (``zero.json``, SI units in every key)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from wristctl.calibration.landmarks import centring_signal


@dataclass(frozen=True)
class TakeUp:
    """The M3 landmark: where the screw's |Iq| rises through the threshold.

    Attributes
    ----------
    motor : str
    position_m : float
        Measured crossing, interpolated [m of nut travel, joint coordinate].
    model_position_m : float
        The model's crossing in its own joint coordinates [m], with the capstans
        where they really were during the search.
    current_threshold_A : float
    below_m, below_A, above_m, above_A : float
        The settled readings that bracket the crossing: position [m] and |Iq| [A].
    deepest_m : float
        The furthest back-off position [m].
    moves : int
        Settled readings taken in the M3 search.
    """

    motor: str
    position_m: float
    model_position_m: float
    current_threshold_A: float
    below_m: float
    below_A: float
    above_m: float
    above_A: float
    deepest_m: float
    moves: int


@dataclass(frozen=True)
class Centre:
    """A capstan landmark: the balance angle (Iq = 0) or the zero-tilt angle.

    Attributes
    ----------
    motor : str
    method : str
        ``"iq"`` or ``"pose"``.
    position_rad : float
        The landmark [rad]: the last settled angle corrected linearly by the residual
        over the slope (a fraction of the tolerance).
    measured_at_rad : float
        The last settled angle [rad].
    model_position_rad : float
        The model's landmark in its own joint coordinates [rad].
    residual : float
        Signal at ``measured_at_rad``: Iq [A] or tilt [rad].
    slope : float
        Signal per capstan angle used last [A/rad or rad/rad].
    moves : int
        Settled readings taken after the first.
    friction_band_rad : float or None
        Where friction held the secant's bracket open: the band's width in capstan
        angle measured by crossing the landmark both ways [rad]; ``position_rad`` is
        its middle.  None when the secant centred within the tolerance.
    """

    motor: str
    method: str
    position_rad: float
    measured_at_rad: float
    model_position_rad: float
    residual: float
    slope: float
    moves: int
    friction_band_rad: float | None = None


@dataclass(frozen=True)
class ZeroResult:
    """What homing found.

    Attributes
    ----------
    offsets : mapping str -> float
        Per motor, the joint coordinate at which the tendons have their configured
        rest lengths [rad for a capstan, m for the screw].
    kinds : mapping str -> str
        ``"capstan"`` or ``"screw"`` per motor.
    take_up : TakeUp
    centres : mapping str -> Centre
    start : mapping str -> float
        Measured positions when homing began [rad, m].
    max_abs_iq_A : mapping str -> float
        Largest |Iq| seen per motor [A].
    final_iq_A : mapping str -> float
        Settled Iq at the zero found, per motor [A].
    final_tilt_rad : tuple of 2 float or None
        Settled palm tilt ``(rx, ry)`` at the zero found, when a pose source exists.
    duration_s : float
        Clock time from the enable request to the disable [s].
    timing : dict, optional
        The stream's cycle counts and times, as a run's summary reports them
        (``ticks``, ``overruns``, ``stalls``, ``lateness_s`` … [s]).
    """

    offsets: Mapping[str, float]
    kinds: Mapping[str, str]
    take_up: TakeUp
    centres: Mapping[str, Centre]
    start: Mapping[str, float]
    max_abs_iq_A: Mapping[str, float]
    final_iq_A: Mapping[str, float]
    final_tilt_rad: tuple[float, float] | None
    duration_s: float
    timing: dict[str, Any] | None = None

    def overlay(self) -> dict[str, Any]:
        """The ``wrist.yaml`` overlay carrying the offsets (gains are left alone)."""
        return {"transmission": {"corrections": {
            name: {_offset_key(self.kinds[name]): float(value)}
            for name, value in self.offsets.items()
        }}}

    def to_json(self) -> dict[str, Any]:
        """A JSON document of the result (SI units in every key)."""
        t = self.take_up
        return {
            "offsets": self.overlay()["transmission"]["corrections"],
            "take_up": {
                "motor": t.motor, "position_m": t.position_m,
                "model_position_m": t.model_position_m,
                "current_threshold_A": t.current_threshold_A,
                "below": {"position_m": t.below_m, "iq_A": t.below_A},
                "above": {"position_m": t.above_m, "iq_A": t.above_A},
                "deepest_m": t.deepest_m, "moves": t.moves,
            },
            "centres": {
                n: {"method": c.method, "position_rad": c.position_rad,
                    "measured_at_rad": c.measured_at_rad,
                    "model_position_rad": c.model_position_rad,
                    centring_signal(c.method).residual_key: c.residual,
                    centring_signal(c.method).slope_key: c.slope,
                    "moves": c.moves, "friction_band_rad": c.friction_band_rad}
                for n, c in self.centres.items()
            },
            "start": {n: {_unit_key("position", self.kinds[n]): v}
                      for n, v in self.start.items()},
            "max_abs_iq_A": dict(self.max_abs_iq_A),
            "final_iq_A": dict(self.final_iq_A),
            "final_tilt_rad": None if self.final_tilt_rad is None else list(self.final_tilt_rad),
            "duration_s": self.duration_s,
            "timing": self.timing,
        }


def _offset_key(kind: str) -> str:
    return "zero_offset_rad" if kind == "capstan" else "zero_offset_m"


def _unit_key(stem: str, kind: str) -> str:
    return f"{stem}_rad" if kind == "capstan" else f"{stem}_m"
