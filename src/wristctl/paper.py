"""The paper's simulation experiments (section 4) and the self-weight sag (§5.2) on the model.

Each experiment is run the way the paper describes it, on any
:class:`~wristctl.statics.WristModel`, and compared with the paper's number:

* **cone** (§4.2, eq. 9, Table 1/2 drive parameters): ``q_i = q_n + A_q sin(f t + 2πi/4)``,
  ``i = 1..4``, quasi-static over one period; the deflection ``2 acos(Q_w)``, its spread,
  the spread of the palm centre's height and the twist about the joint axis (the
  paper's ``Q_y``: NTRT's y is our z);
* **antagonistic limits** (§4.2): single (q1 shortest, q3 longest, q2 = q4 = q_n) and
  double (q1, q2 shortest, q3, q4 longest), reached by driving slowly from neutral;
  the double limit is also read on the cone at its diagonal phase (``f t = 3π/4``,
  where q1 = q2 are shortest), the other reading of "double" the text allows;
* **stiffness** (§4.3, Fig. 8/9): a force at the centre of the palm along the joint
  axis (axial, NTRT y) and along x and the x–y bisector (radial, NTRT x and the x–z
  bisector), the palm free to rotate; stiffness = force / displacement of the centre
  along it, for all four rest lengths from 35 mm down to 10 mm, under a 0.1 N and a
  1 N test load (the paper states none, so a target must hold under both).  The paper prints
  these in N m⁻¹, but 1.6–17 N/m would sag the 0.163 kg palm by 0.1–1 m where the rig
  sags 9.5 mm; NTRT works in centimetres, so they are read as **N/cm** (×100 N/m);
* **range of motion against radial stiffness** (Fig. 10): at each neutral rest length
  ``q_n`` the largest single-antagonistic amplitude ``A_q ≤ q_n`` before a collision
  (a contact that is not already active at neutral: a carpal resting on the forearm
  is not a collision) or a loss of tension (a tendon below its minimum tension) —
  "q_n and A_q are set to keep the joint from collision or losing tension" — and the
  tilt it reaches, against the radial stiffness at that ``q_n``;
* **sag** (§5.2): the joint horizontal (gravity across the axis) at neutral; the drift
  of the palm centre from the axis along gravity.

All lengths in metres and angles in radians inside; the report rows carry their unit.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wristctl.statics.model import EquilibriumResult, WristModel

FloatArray = NDArray[np.float64]
MM = 1e-3

# Table 2 drive parameters and the paper's experiment settings.
Q_NEUTRAL_M = 0.030
AMPLITUDE_M = 0.030
FREQUENCY_RAD_S = 2.0
STIFFNESS_REST_LENGTHS_M = (0.035, 0.030, 0.025, 0.020, 0.015, 0.010)
ROM_REST_LENGTHS_M = (0.035, 0.030, 0.026, 0.022, 0.019, 0.016, 0.013, 0.010, 0.008, 0.006)
"""Fig. 10 spans the stiffness, not a rest-length range: the curve goes on below the
§4.3 sweep's 10 mm so that the model's ROM is found where it reaches 13 N/cm."""
LOAD_N = 0.1
"""Test load of the stiffness experiment [N] (the paper does not state its size; small
enough that the secant is the tangent stiffness to < 1 %)."""
LARGE_LOAD_N = 1.0
"""The second test load [N]: a stiffness target holds under both."""
DIAGONAL_PHASE_RAD = 0.75 * math.pi
"""``f t`` of eq. 9 at which q1 = q2 are shortest and q3 = q4 longest: the cone's
reading of the double antagonistic limit."""
N_PER_CM = 100.0


@dataclass(frozen=True)
class Target:
    """A number the paper reports and how close the model must come.

    Attributes
    ----------
    key : str
    label : str
    paper : float
        The paper's value in ``unit``.
    unit : str
    tolerance : float or None
        Allowed difference (absolute in ``unit``, or a fraction when ``relative``); None
        for a number reported for comparison only.
    relative : bool
    source : str
        Where in the paper the number is.
    """

    key: str
    label: str
    paper: float
    unit: str
    tolerance: float | None
    relative: bool
    source: str

    def passes(self, value: float) -> bool | None:
        """Whether ``value`` is within the tolerance (None without a target)."""
        if self.tolerance is None:
            return None
        if not math.isfinite(value):
            return False
        allowed = self.tolerance * abs(self.paper) if self.relative else self.tolerance
        return abs(value - self.paper) <= allowed

    @property
    def target_text(self) -> str:
        """The tolerance as text (``±1 deg``, ``±20 %``, ``-``)."""
        if self.tolerance is None:
            return "-"
        if self.relative:
            return f"±{self.tolerance * 100:g} %"
        return f"±{self.tolerance:g} {self.unit}"


TARGETS = (
    Target("cone_deflection_deg", "cone deflection, mean", 32.54, "deg", 1.0, False,
           "§4.2, Fig. 7 (eq. 9, q_n = A_q = 30 mm)"),
    Target("cone_deflection_std_deg", "cone deflection, std", 0.34, "deg", None, False,
           "§4.2"),
    Target("cone_height_std_mm", "cone palm-centre height, std", 0.025, "mm", None, False,
           "§4.2 (NTRT y = our z)"),
    Target("cone_twist_max", "cone twist component, max abs (paper Q_y)", 0.0, "-", None, False,
           "§4.2, Fig. 7"),
    Target("single_limit_deg", "single antagonistic limit", 31.25, "deg", 1.5, False,
           "§4.2, Fig. 5 left"),
    Target("double_limit_deg", "double antagonistic limit", 33.65, "deg", 1.5, False,
           "§4.2, Fig. 5 right"),
    Target("double_limit_cone_deg", "double limit, cone at its diagonal phase", 33.65,
           "deg", None, False, "§4.2: q1 = q2 shortest on eq. 9's cone, f t = 3π/4"),
    Target("axial_35_N_per_m", "axial stiffness, q = 35 mm", 36.77 * N_PER_CM, "N/m", 0.20,
           True, "§4.3, Fig. 9 (read as N/cm)"),
    Target("axial_10_N_per_m", "axial stiffness, q = 10 mm", 46.47 * N_PER_CM, "N/m", 0.20,
           True, "§4.3, Fig. 9 (read as N/cm)"),
    Target("axial_growth", "axial growth 35 -> 10 mm", 46.47 / 36.77, "x", None, False,
           "§4.3"),
    Target("radial_35_N_per_m", "radial stiffness (x), q = 35 mm", 1.63 * N_PER_CM, "N/m",
           0.20, True, "§4.3, Fig. 9 (read as N/cm)"),
    Target("radial_10_N_per_m", "radial stiffness (x), q = 10 mm", 17.44 * N_PER_CM, "N/m",
           0.20, True, "§4.3, Fig. 9 (read as N/cm)"),
    Target("radial_growth", "radial growth 35 -> 10 mm", 17.44 / 1.63, "x", 0.25, True,
           "§4.3"),
    Target("axial_35_1N_N_per_m", "axial stiffness, q = 35 mm, 1 N load", 36.77 * N_PER_CM,
           "N/m", 0.20, True, "§4.3, Fig. 9 (read as N/cm; the load is not stated)"),
    Target("axial_10_1N_N_per_m", "axial stiffness, q = 10 mm, 1 N load", 46.47 * N_PER_CM,
           "N/m", 0.20, True, "§4.3, Fig. 9 (read as N/cm; the load is not stated)"),
    Target("radial_35_1N_N_per_m", "radial stiffness (x), q = 35 mm, 1 N load",
           1.63 * N_PER_CM, "N/m", 0.20, True,
           "§4.3, Fig. 9 (read as N/cm; the load is not stated)"),
    Target("radial_10_1N_N_per_m", "radial stiffness (x), q = 10 mm, 1 N load",
           17.44 * N_PER_CM, "N/m", 0.20, True,
           "§4.3, Fig. 9 (read as N/cm; the load is not stated)"),
    Target("axial_20_N_per_m", "axial stiffness, q = 20 mm (shape)",
           36.77 * N_PER_CM + (46.47 - 36.77) * N_PER_CM * 15.0 / 25.0, "N/m", None, False,
           "§4.3 'linearly increases': the straight line at 20 mm"),
    Target("radial_20_N_per_m", "radial stiffness (x), q = 20 mm (shape)",
           1.63 * N_PER_CM * (17.44 / 1.63) ** (15.0 / 25.0), "N/m", None, False,
           "§4.3 'logarithmic growth': geometric interpolation at 20 mm"),
    Target("radial_diag_over_x_35", "radial 45 deg / radial x, q = 35 mm", 1.0, "x", None,
           False, "§4.3 ('basically the same')"),
    Target("rom_at_250_deg", "ROM at radial 250 N/m", 30.0, "deg", 5.0, False,
           "§4.3, Fig. 10 (2.5 N/cm)"),
    Target("rom_at_1300_deg", "ROM at radial 1300 N/m", 5.0, "deg", 2.5, False,
           "§4.3, Fig. 10 (13 N/cm)"),
    Target("sag_mm", "self-weight sag, horizontal", 9.5, "mm", 0.15, True,
           "§5.2 sag (a), Fig. 12 (prototype)"),
)
TARGET_BY_KEY = {t.key: t for t in TARGETS}


def cone_rest_lengths(time_s: FloatArray, q_n: float = Q_NEUTRAL_M, amplitude: float = AMPLITUDE_M,
                      frequency: float = FREQUENCY_RAD_S) -> FloatArray:
    """Eq. 9: ``q_i = q_n + A_q sin(f t + 2πi/4)``, ``i = 1..4``, shape (N, 4) [m].

    Rest lengths below 0 (``A_q > q_n``) are clipped to 0, a cable cannot be shorter.
    """
    t = np.asarray(time_s, dtype=float)[:, None]
    phase = 2.0 * math.pi * np.arange(1, 5) / 4.0
    return np.maximum(q_n + amplitude * np.sin(frequency * t + phase), 0.0)


def deflection(quaternion: FloatArray) -> float:
    """Joint deflection angle ``2 acos(|Q_w|)`` [rad]."""
    return 2.0 * math.acos(min(1.0, abs(float(quaternion[0]))))


def palm_centre(eq: EquilibriumResult) -> FloatArray:
    """World position of the palm's centre (its centre of mass) [m]."""
    m = eq.model
    i = m.geometry.palm
    return eq.positions[i] + eq.rotations[i] @ m.geometry.com_local[i]


def drive(model: WristModel, rest_lengths: Sequence[float] | FloatArray,
          start: EquilibriumResult | None = None, steps: int = 8) -> EquilibriumResult:
    """Drive slowly (``steps`` warm-started solves) from ``start`` to ``rest_lengths``.

    The paper's NTRT runs move the tendons continuously; with contact the branch
    matters, so a limit configuration is reached the same way rather than by a cold
    solve that may land on another equilibrium.
    """
    eq = start if start is not None else model.equilibrium()
    u0 = eq.tendon_rest_lengths
    target = np.asarray(rest_lengths, dtype=float)
    for s in np.linspace(0.0, 1.0, steps + 1)[1:]:
        eq = model.equilibrium(u0 + s * (target - u0), gravity=eq.gravity, start=eq)
    return eq


@dataclass(frozen=True)
class ConeRun:
    """The quasi-static cone of eq. 9 (arrays over time samples)."""

    time_s: FloatArray
    rest_lengths_m: FloatArray
    quaternions: FloatArray
    deflection_rad: FloatArray
    centre_m: FloatArray
    active_contacts: tuple[tuple[str, ...], ...]


def run_cone(model: WristModel, q_n: float = Q_NEUTRAL_M, amplitude: float = AMPLITUDE_M,
             frequency: float = FREQUENCY_RAD_S, samples: int = 72) -> ConeRun:
    """One period of the cone, quasi-static, each sample warm-started from the last."""
    period = 2.0 * math.pi / frequency
    t = np.linspace(0.0, period, samples + 1)
    rest = cone_rest_lengths(t, q_n, amplitude, frequency)
    eq = drive(model, rest[0], drive(model, [q_n] * 4))
    quats, centres, active = [], [], []
    for u in rest:
        eq = model.equilibrium(u, start=eq)
        quats.append(eq.palm_quaternion)
        centres.append(palm_centre(eq))
        active.append(eq.active_contacts)
    q = np.array(quats)
    return ConeRun(t, rest, q, np.array([deflection(x) for x in q]), np.array(centres),
                   tuple(active))


def antagonistic_limits(model: WristModel, q_n: float = Q_NEUTRAL_M,
                        amplitude: float = AMPLITUDE_M
                        ) -> tuple[EquilibriumResult, EquilibriumResult]:
    """The single and the double antagonistic limit configurations (§4.2, Fig. 5)."""
    neutral = drive(model, [q_n] * 4)
    lo, hi = max(q_n - amplitude, 0.0), q_n + amplitude
    single = drive(model, [lo, q_n, hi, q_n], neutral)
    double = drive(model, [lo, lo, hi, hi], neutral)
    return single, double


def loaded_stiffness(model: WristModel, eq: EquilibriumResult, direction: Sequence[float],
                     load_N: float = LOAD_N) -> float:
    """Force / displacement of the palm centre along a force at the centre [N/m] (Fig. 8).

    The palm is free to rotate; the force acts at the centre, so the wrench at the palm
    frame origin carries its moment.
    """
    n = np.asarray(direction, dtype=float)
    n = n / np.linalg.norm(n)
    c0 = palm_centre(eq)
    force = load_N * n
    torque = np.cross(c0 - eq.palm_position, force)
    loaded = model.equilibrium(eq.tendon_rest_lengths, gravity=eq.gravity,
                               wrench=np.concatenate((force, torque)), start=eq)
    return load_N / float((palm_centre(loaded) - c0) @ n)


_AXIAL = (0.0, 0.0, 1.0)
_RADIAL_X = (1.0, 0.0, 0.0)
_RADIAL_DIAG = (1.0, 1.0, 0.0)


@dataclass(frozen=True)
class StiffnessSweep:
    """Stiffness at the palm centre against the (equal) rest length of all four tendons,
    under one test load."""

    load_N: float
    rest_length_m: FloatArray
    axial_N_per_m: FloatArray
    radial_x_N_per_m: FloatArray
    radial_diag_N_per_m: FloatArray
    active_contacts: tuple[tuple[str, ...], ...]


def stiffness_sweep(model: WristModel,
                    rest_lengths: Sequence[float] = STIFFNESS_REST_LENGTHS_M,
                    load_N: float = LOAD_N) -> StiffnessSweep:
    """§4.3: shorten all four tendons and load the palm centre at each length with a
    force of ``load_N`` [N]."""
    rows, active = [], []
    eq = None
    for q in rest_lengths:
        eq = drive(model, [q] * 4, eq, steps=2)
        rows.append([loaded_stiffness(model, eq, d, load_N)
                     for d in (_AXIAL, _RADIAL_X, _RADIAL_DIAG)])
        active.append(eq.active_contacts)
    a = np.array(rows)
    return StiffnessSweep(float(load_N), np.array(rest_lengths, dtype=float), a[:, 0],
                          a[:, 1], a[:, 2], tuple(active))


def _tilt_of(eq: EquilibriumResult) -> float:
    return deflection(eq.palm_quaternion)


def rom_at(model: WristModel, q_n: float, tension_min_N: float = 0.0,
           iterations: int = 14) -> tuple[float, float, str]:
    """Range of motion at neutral rest length ``q_n`` (Fig. 10).

    The largest single-antagonistic amplitude ``A ≤ q_n`` (q1 = q_n − A, q3 = q_n + A)
    with no new contact (one not active at neutral: a body resting on another there
    is the joint's neutral, not a collision) and every tendon above
    ``tension_min_N``, by bisection on ``A`` along the slowly driven branch.

    Returns
    -------
    rom_rad : float
        Deflection at that amplitude [rad] (0 when neutral itself is slack).
    amplitude_m : float
    binding : str
        ``"collision"``, ``"tension"`` or ``"rest length 0"``.
    """
    neutral = drive(model, [q_n] * 4)

    def state(a: float, start: EquilibriumResult) -> EquilibriumResult:
        return drive(model, [q_n - a, q_n, q_n + a, q_n], start, steps=2)

    resting = set(neutral.active_contacts)

    def failure(eq: EquilibriumResult) -> str | None:
        if set(eq.active_contacts) - resting:
            return "collision"
        if np.min(eq.tendon_tensions) <= tension_min_N:
            return "tension"
        return None

    if failure(neutral) is not None:
        return 0.0, 0.0, str(failure(neutral))
    top = state(q_n, drive(model, [q_n * 0.5, q_n, q_n * 1.5, q_n], neutral))
    if failure(top) is None:
        return _tilt_of(top), q_n, "rest length 0"
    lo, hi, lo_eq, why = 0.0, q_n, neutral, str(failure(top))
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        eq = state(mid, lo_eq)
        f = failure(eq)
        if f is None:
            lo, lo_eq = mid, eq
        else:
            hi, why = mid, f
    return _tilt_of(lo_eq), lo, why


@dataclass(frozen=True)
class RomCurve:
    """ROM and radial stiffness (x, at the palm centre) over neutral rest lengths."""

    rest_length_m: FloatArray
    radial_N_per_m: FloatArray
    rom_rad: FloatArray
    binding: tuple[str, ...]

    @property
    def monotone(self) -> bool:
        """Does the ROM never grow as the radial stiffness grows (Fig. 10's shape)?"""
        order = np.argsort(self.radial_N_per_m)
        return bool(np.all(np.diff(self.rom_rad[order]) <= 0.0))

    def rom_at_stiffness(self, k_N_per_m: float) -> float:
        """ROM [rad] at a radial stiffness, interpolated in log stiffness (NaN outside)."""
        order = np.argsort(self.radial_N_per_m)
        logk = np.log(self.radial_N_per_m[order])
        x = math.log(k_N_per_m)
        if not logk[0] <= x <= logk[-1]:
            return math.nan
        return float(np.interp(x, logk, self.rom_rad[order]))


def rom_curve(model: WristModel, rest_lengths: Sequence[float] = ROM_REST_LENGTHS_M,
              tension_min_N: float = 0.0) -> RomCurve:
    """Fig. 10: :func:`rom_at` and the radial stiffness at each neutral rest length."""
    k, rom, why = [], [], []
    for q in rest_lengths:
        k.append(loaded_stiffness(model, drive(model, [q] * 4), _RADIAL_X))
        r, _, b = rom_at(model, q, tension_min_N)
        rom.append(r)
        why.append(b)
    return RomCurve(np.array(rest_lengths, dtype=float), np.array(k), np.array(rom), tuple(why))


def sag(model: WristModel, q_n: float = Q_NEUTRAL_M) -> tuple[float, EquilibriumResult]:
    """§5.2: horizontal mount (gravity along −x) at neutral; drift of the palm centre [m].

    The joint is first solved without gravity (the palm aligned with the base, as on the
    rig before it is turned), then gravity is applied across the axis.
    """
    g = float(np.linalg.norm(model.default_gravity))
    aligned = model.equilibrium([q_n] * 4, gravity=[0.0, 0.0, 0.0])
    eq = model.equilibrium([q_n] * 4, gravity=[-g, 0.0, 0.0], start=aligned)
    return float(palm_centre(aligned)[0] - palm_centre(eq)[0]), eq


@dataclass
class Reproduction:
    """All experiments and the comparison rows."""

    values: dict[str, float]
    cone: ConeRun
    single: EquilibriumResult
    double: EquilibriumResult
    sweep: StiffnessSweep
    sweep_large_load: StiffnessSweep
    rom: RomCurve
    sag_state: EquilibriumResult

    def rows(self) -> list[dict[str, Any]]:
        """One row per target: paper, model (None when it cannot be evaluated, e.g. a
        stiffness outside the model's range), ratio, tolerance, pass."""
        out = []
        for t in TARGETS:
            v = self.values[t.key]
            finite = math.isfinite(v)
            ratio = v / t.paper if t.paper != 0.0 and finite else None
            out.append({"key": t.key, "label": t.label, "unit": t.unit, "paper": t.paper,
                        "model": v if finite else None, "ratio": ratio, "target": t.target_text,
                        "pass": t.passes(v), "source": t.source})
        out.append({"key": "double_above_single", "label": "double limit above single",
                    "unit": "-", "paper": 1.0, "model": float(self.values["double_limit_deg"]
                                                              > self.values["single_limit_deg"]),
                    "ratio": None, "target": "true",
                    "pass": self.values["double_limit_deg"] > self.values["single_limit_deg"],
                    "source": "§4.2"})
        monotone = self.rom.monotone
        out.append({"key": "rom_monotone", "label": "ROM falls as radial stiffness grows",
                    "unit": "-", "paper": 1.0, "model": float(monotone), "ratio": None,
                    "target": "true", "pass": monotone, "source": "§4.3, Fig. 10"})
        return out


def reproduce(model: WristModel, progress: Callable[[str], None] | None = None
              ) -> Reproduction:
    """Run every experiment on ``model``; values in the units of :data:`TARGETS`."""
    say = progress or (lambda _msg: None)
    say("cone (eq. 9)")
    cone = run_cone(model)
    say("antagonistic limits")
    single, double = antagonistic_limits(model)
    say(f"stiffness sweep 35 -> 10 mm under {LOAD_N:g} N and {LARGE_LOAD_N:g} N")
    sweep = stiffness_sweep(model)
    large = stiffness_sweep(model, load_N=LARGE_LOAD_N)
    say("range of motion against stiffness")
    rom = rom_curve(model, tension_min_N=model.config.limits.tension_min_N)
    say("horizontal sag")
    sag_m, sag_state = sag(model)
    i35 = int(np.argmin(np.abs(sweep.rest_length_m - 0.035)))
    i10 = int(np.argmin(np.abs(sweep.rest_length_m - 0.010)))
    i20 = int(np.argmin(np.abs(sweep.rest_length_m - 0.020)))
    d = np.degrees(cone.deflection_rad[:-1])  # the last sample repeats the first
    v = {
        "cone_deflection_deg": float(np.mean(d)),
        "cone_deflection_std_deg": float(np.std(d)),
        "cone_height_std_mm": float(np.std(cone.centre_m[:-1, 2]) * 1e3),
        "cone_twist_max": float(np.max(np.abs(cone.quaternions[:, 3]))),
        "single_limit_deg": math.degrees(_tilt_of(single)),
        "double_limit_deg": math.degrees(_tilt_of(double)),
        "double_limit_cone_deg": math.degrees(float(np.interp(
            DIAGONAL_PHASE_RAD / FREQUENCY_RAD_S, cone.time_s, cone.deflection_rad))),
        "axial_35_N_per_m": float(sweep.axial_N_per_m[i35]),
        "axial_10_N_per_m": float(sweep.axial_N_per_m[i10]),
        "axial_growth": float(sweep.axial_N_per_m[i10] / sweep.axial_N_per_m[i35]),
        "radial_35_N_per_m": float(sweep.radial_x_N_per_m[i35]),
        "radial_10_N_per_m": float(sweep.radial_x_N_per_m[i10]),
        "radial_growth": float(sweep.radial_x_N_per_m[i10] / sweep.radial_x_N_per_m[i35]),
        "axial_35_1N_N_per_m": float(large.axial_N_per_m[i35]),
        "axial_10_1N_N_per_m": float(large.axial_N_per_m[i10]),
        "radial_35_1N_N_per_m": float(large.radial_x_N_per_m[i35]),
        "radial_10_1N_N_per_m": float(large.radial_x_N_per_m[i10]),
        "axial_20_N_per_m": float(sweep.axial_N_per_m[i20]),
        "radial_20_N_per_m": float(sweep.radial_x_N_per_m[i20]),
        "radial_diag_over_x_35": float(sweep.radial_diag_N_per_m[i35]
                                       / sweep.radial_x_N_per_m[i35]),
        "rom_at_250_deg": math.degrees(rom.rom_at_stiffness(250.0)),
        "rom_at_1300_deg": math.degrees(rom.rom_at_stiffness(1300.0)),
        "sag_mm": sag_m * 1e3,
    }
    return Reproduction(v, cone, single, double, sweep, large, rom, sag_state)


# -- the Table 2 mechanism with its unstated parameters ---------------------------

#: Table 2 of the paper [SI].
TABLE2 = {
    "m_p_kg": 0.163, "m_c_kg": 0.244, "S_N_per_m": 800.0, "C_N_s_per_m": 10.0,
    "w_m": 0.05, "h_m": 0.03, "w_c_m": 0.02, "h_c_m": 0.06, "q_n_m": 0.03,
}


READINGS = ("round", "square", "corners")
"""The readings of Table 2's widths (:class:`Unstated`'s ``section``)."""


@dataclass(frozen=True)
class Unstated:
    """The parameters the paper does not state (what :func:`table2_document` needs).

    Attributes
    ----------
    section : {"round", "square", "corners"}
        Table 2's w and w_c read as diameters (nodes on the rim, the outer ones on the
        axes and the carpal ones at 45°), as square sides (nodes on the corners:
        radius ``w/√2``, ``w_c/√2``, square plates), or as the corners reading: the
        tendon nodes on the corners of the w square, the carpal's on the corners of its
        w_c × w_c × h_c box (so at ``h_c/2``, whatever ``carpal_node_height_m``), round
        plates through the nodes (diameter ``w√2``) with through-openings
        (``opening_diameter_m`` required) and a round carpal through its corners.
    tendon_stiffness_N_per_m : float
        Effective stiffness of an active tendon.
    spring_free_length_m : float
        Free length of the passive springs (stiffness S of Table 2).
    carpal_node_height_m : float
        Height of the carpal's node planes from its centre (``h_c/2`` when the nodes sit
        on its ends).
    node_inset_m : float
        Depth of the tendon-node plane inside each plate, from the face towards the
        other plate (sets the palm–forearm gap and, with h, where the carpal stops).
    contact_stiffness_N_per_m : float
        Penalty stiffness of the contacts (model error ``f / k_c``).
    max_tension_N : float or None
        Tension cap of the four tendons (NTRT's actuator limit; None: no cap) [N].
    opening_diameter_m : float
        Through-opening of both plates (0: a pocket with a bottom) [m].
    """

    section: str = "round"
    tendon_stiffness_N_per_m: float = 800.0
    spring_free_length_m: float = 0.015
    carpal_node_height_m: float = 0.03
    node_inset_m: float = 0.0
    contact_stiffness_N_per_m: float = 1e6
    max_tension_N: float | None = None
    opening_diameter_m: float = 0.0

    def node_radii_m(self) -> tuple[float, float]:
        """Radius of the outer (tendon) nodes and of the carpal nodes [m]."""
        f = 1.0 if self.section == "round" else math.sqrt(2.0)
        return 0.5 * TABLE2["w_m"] * f, 0.5 * TABLE2["w_c_m"] * f


def table2_document(base: dict[str, Any], p: Unstated) -> dict[str, Any]:
    """A wrist document (``wrist.yaml`` schema) of Table 2 with the unstated parameters.

    ``base`` supplies everything Table 2 does not touch (transmission, limits, solver,
    node and element names and topology, which must be the default mechanism's).
    """
    import copy

    if p.section not in READINGS:
        raise ValueError(f"section must be one of {READINGS}, got {p.section!r}")
    corners = p.section == "corners"
    if corners and not p.opening_diameter_m > 0.0:
        raise ValueError("the corners reading has through-openings: opening_diameter_m "
                         f"must be > 0, got {p.opening_diameter_m}")
    doc = copy.deepcopy(dict(base))
    R, rc = p.node_radii_m()
    outer = {"N1": 90.0, "N2": 180.0, "N3": 270.0, "N4": 0.0}
    nodes = doc["nodes"]
    for i, (name, deg) in enumerate(outer.items()):
        xy = [R * math.cos(math.radians(deg)), R * math.sin(math.radians(deg))]
        nodes[name]["position_m"] = [*xy, 0.0]
        nodes[f"N{i + 5}"]["position_m"] = [*xy, 0.0]
    zc = 0.5 * TABLE2["h_c_m"] if corners else p.carpal_node_height_m
    for j in range(4):
        a = math.radians(45.0 + 90.0 * j)
        xy = [rc * math.cos(a), rc * math.sin(a)]
        nodes[f"N{9 + j}"]["position_m"] = [*xy, -zc]
        nodes[f"N{13 + j}"]["position_m"] = [*xy, zc]
    for el in doc["elements"]:
        if el["kind"] == "tendon":
            el["stiffness_N_per_m"] = p.tendon_stiffness_N_per_m
            el["rest_length_m"] = TABLE2["q_n_m"]
            el.pop("max_tension_N", None)
            if p.max_tension_N is not None:
                el["max_tension_N"] = p.max_tension_N
        else:
            el["stiffness_N_per_m"] = TABLE2["S_N_per_m"]
            el["rest_length_m"] = p.spring_free_length_m
            el["damping_N_s_per_m"] = TABLE2["C_N_s_per_m"]
    h = TABLE2["h_m"]
    bodies = doc["bodies"]
    bodies["palm"]["mass_kg"] = TABLE2["m_p_kg"]
    bodies["palm"]["com_m"] = [0.0, 0.0, 0.5 * h - p.node_inset_m]
    bodies["carpal"]["mass_kg"] = TABLE2["m_c_kg"]
    bodies["forearm"]["com_m"] = [0.0, 0.0, p.node_inset_m - 0.5 * h]
    # Square plates carry the tendon nodes on their corners (on the axes); the
    # carpal's corners are where its nodes are (45°).
    # The corners reading's round plates and carpal pass through their corner nodes.
    plate = {"width_m": 2.0 * R if corners else TABLE2["w_m"], "thickness_m": h,
             "node_inset_m": p.node_inset_m, "corner_angle_deg": 0.0}
    if p.opening_diameter_m:
        plate["opening_diameter_m"] = p.opening_diameter_m
    doc["contact"] = {
        "stiffness_N_per_m": p.contact_stiffness_N_per_m,
        "section": "round" if corners else p.section,
        "rim_points": 24,
        "plates": {"forearm": {**plate, "facing": 1}, "palm": {**plate, "facing": -1}},
        "carpal": {"body": "carpal", "width_m": 2.0 * rc if corners else TABLE2["w_c_m"],
                   "height_m": TABLE2["h_c_m"], "corner_angle_deg": 45.0},
    }
    return doc


def table2_model(base: dict[str, Any], p: Unstated) -> WristModel:
    """:func:`table2_document` as a checked model (raises ConfigError when unstable)."""
    from wristctl.config._schema import Where
    from wristctl.config.wrist import parse_wrist_config

    return WristModel.from_wrist_config(
        parse_wrist_config(table2_document(base, p), Where(f"<Table 2 + {p}>")))
