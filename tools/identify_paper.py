#!/usr/bin/env python3
"""Identify the parameters the paper does not state from the numbers it reports.

The "measurements" are section 4's NTRT results (:data:`wristctl.paper.TARGETS` with
a tolerance, the stiffness read as N/cm, each stiffness row under a 0.1 N and a 1 N
test load), the double limit above the single and Fig. 10 falling monotonically; the
9.5 mm sag of section 5.2 is the prototype's measurement and is left to the virtual
prototype (``config/plants/prototype.yaml``), not fitted here.  A constraint: no body
contact may carry load at neutral in any stiffness state (a stiffness that hinges on a
resting contact depends on the test load).  The model is Table 2 plus the unstated
parameters of :class:`wristctl.paper.Unstated`, in one of the readings of
:data:`READINGS`; the tendons' tension cap (NTRT's actuator limit) is a free parameter.

For each reading: a known start (:data:`STARTS`) and seeded random ones, a global search
(``scipy.optimize.differential_evolution``, seeded) and ``scipy.optimize.least_squares``
from its best point, every experiment re-run per evaluation, residuals in units of
each target's tolerance (σ = one tolerance).  The problem is not smooth (contacts
open and close, the ROM is a bisection, verdicts are steps), so the uncertainties are
**profiles**: each parameter is stepped away from the minimum, the others re-fitted at
every step, until the cost has risen by 1; the interval is where it has not.  Inside
it the tool checks whether any verdict flips (along the profile, and moving that one
parameter alone).  The calibration's column screen
(:func:`wristctl.calibration.identifiability.screen`) still reports which parameters
the numbers cannot separate, and the linearised ``sqrt(diag((JᵀJ)⁻¹))`` is kept beside
the profile for comparison.

``--write-config`` (no argument) rewrites ``config/wrist.yaml``, the default mechanism,
with the reading named by ``--default`` (a provenance comment per value);
``--write-readings DIR`` writes every identified reading to ``DIR/wrist_<reading>.yaml``.
``--no-fit`` skips the search and the least squares and re-renders at the parameters of
the current ``wrist.yaml`` (or ``--start``).

Usage: ``python tools/identify_paper.py [--sections R ...] [--starts N] [--out FILE]
[--write-config [FILE]] [--default READING] [--write-readings DIR] [--no-fit]
[--no-profile]``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import platform
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
from scipy.optimize import differential_evolution, least_squares

from wristctl.calibration.identifiability import jacobian, screen, standard_uncertainties
from wristctl.config.wrist import load_wrist_config
from wristctl.errors import WristError
from wristctl.paper import (
    TARGETS,
    Reproduction,
    Unstated,
    reproduce,
    table2_document,
    table2_model,
)

#: Per parameter: lower and upper bound, scale of the search coordinates, profile step.
BOUNDS = {
    "tendon_stiffness_N_per_m": (200.0, 3000.0, 500.0, 20.0),
    "spring_free_length_m": (0.004, 0.035, 0.005, 0.0002),
    "carpal_node_height_m": (0.015, 0.030, 0.005, 0.0001),
    "node_inset_m": (0.0, 0.016, 0.003, 0.0001),
    "max_tension_N": (5.0, 60.0, 5.0, 0.5),
}
ROUND_OPENING_M = 0.03
"""Through-opening of the round reading's plates without a pocket (assumed: between the
20 mm carpal and the 50 mm plate; no experiment reaches its wall, the fit reports it)."""
CORNERS_OPENING_M = 0.05
"""Through-opening of the corners reading's plates (assumed: between the carpal's
28.3 mm diagonal and the 70.7 mm plate; no experiment reaches its wall)."""
_ALL = tuple(BOUNDS)
_NO_HEIGHT = tuple(n for n in _ALL if n != "carpal_node_height_m")
#: reading → (Unstated.section, opening diameter [m], free parameters).
READINGS = {
    "round": ("round", 0.0, _ALL),
    "round-open": ("round", ROUND_OPENING_M, _ALL),
    "square": ("square", 0.0, _ALL),
    "corners": ("corners", CORNERS_OPENING_M, _NO_HEIGHT),
}
#: A start per reading besides the random ones (most random points of the box give an
#: unstable or contact-bound model): the round reading's previous minimum, and for
#: the others a hand-found point that runs every experiment.
STARTS = {
    "round": {"tendon_stiffness_N_per_m": 541.553, "spring_free_length_m": 0.0100582,
              "carpal_node_height_m": 0.0211135, "node_inset_m": 0.0114543,
              "max_tension_N": 60.0},
    "round-open": {"tendon_stiffness_N_per_m": 541.553, "spring_free_length_m": 0.0100582,
                   "carpal_node_height_m": 0.0211135, "node_inset_m": 0.0114543,
                   "max_tension_N": 60.0},
    "square": {"tendon_stiffness_N_per_m": 529.0, "spring_free_length_m": 0.018,
               "carpal_node_height_m": 0.0185, "node_inset_m": 0.00813,
               "max_tension_N": 60.0},
    "corners": {"tendon_stiffness_N_per_m": 856.0, "spring_free_length_m": 0.026,
                "node_inset_m": 0.0083, "max_tension_N": 14.0},
}
JUDGED = [t for t in TARGETS if t.tolerance is not None and t.key != "sag_mm"]
EXTRA = ("double_above_single", "rom_monotone", "neutral_contacts")
RESIDUAL_KEYS = [t.key for t in JUDGED] + list(EXTRA)
_PROFILE_STEPS = 30
_MISS = 10.0  # residual of an experiment that does not run / a NaN (out of range)
_CONTACT_WEIGHT = 3.0  # residual per stiffness state resting on a contact (a constraint)


def unstated(reading: str, params: dict[str, float]) -> Unstated:
    """The :class:`Unstated` of ``reading`` at ``params`` (absent ones at defaults)."""
    section, opening, _free = READINGS[reading]
    kw = {k: float(v) for k, v in params.items()}
    if kw.get("max_tension_N", 0.0) >= BOUNDS["max_tension_N"][1]:
        kw["max_tension_N"] = None  # the upper bound is no cap (the limits' 60 N)
    return Unstated(section, opening_diameter_m=opening, **kw)


def residuals_of(rep: Reproduction) -> np.ndarray:
    """Target residuals in units of each tolerance (NaN → a fixed large miss), then the
    two shape verdicts (0 or 1) and the resting contacts at neutral."""
    values = rep.values
    out = []
    for t in JUDGED:
        v = values[t.key]
        tol = t.tolerance * abs(t.paper) if t.relative else t.tolerance
        out.append((v - t.paper) / tol if math.isfinite(v) else _MISS)
    out.append(0.0 if values["double_limit_deg"] > values["single_limit_deg"] else 1.0)
    out.append(0.0 if rep.rom.monotone else 1.0)
    out.append(_CONTACT_WEIGHT * sum(1 for a in rep.sweep.active_contacts if a))
    return np.clip(np.array(out), -1e3, 1e3)


def verdicts_of(rep: Reproduction) -> dict[str, bool]:
    """``wristctl paper``'s verdict per judged row (its 17, the sag included)."""
    return {r["key"]: bool(r["pass"]) for r in rep.rows() if r["pass"] is not None}


@dataclasses.dataclass
class Problem:
    """One reading's search space: the free parameters, their bounds and scales, and
    the parameters held (a profile holds one more)."""

    base: dict
    reading: str
    free: tuple[str, ...]
    held: dict[str, float] = dataclasses.field(default_factory=dict)

    @property
    def lower(self) -> np.ndarray:
        return np.array([BOUNDS[n][0] for n in self.free])

    @property
    def upper(self) -> np.ndarray:
        return np.array([BOUNDS[n][1] for n in self.free])

    @property
    def scale(self) -> np.ndarray:
        return np.array([BOUNDS[n][2] for n in self.free])

    def params(self, x: np.ndarray) -> dict[str, float]:
        """The held and the free parameters at ``x`` (SI units) by name."""
        return {**self.held, **dict(zip(self.free, (float(v) for v in x), strict=True))}

    def run(self, x: np.ndarray) -> tuple[np.ndarray, Reproduction | None]:
        """Residuals and the experiments at ``x`` (SI); a model that cannot be built or
        run gives the fixed large miss and None."""
        try:
            rep = reproduce(table2_model(self.base, unstated(self.reading, self.params(x))))
        except (WristError, ValueError):
            return np.full(len(RESIDUAL_KEYS), _MISS), None
        return residuals_of(rep), rep

    def fun(self, z: np.ndarray) -> np.ndarray:
        """Residuals at scaled coordinates ``z`` (clipped into the bounds)."""
        return self.run(np.clip(z * self.scale, self.lower, self.upper))[0]

    def fit(self, x0: np.ndarray, max_nfev: int) -> np.ndarray:
        """``least_squares`` from ``x0`` (SI) within the bounds; the minimum (SI)."""
        z0 = np.clip(x0, self.lower, self.upper) / self.scale
        res = least_squares(self.fun, z0, bounds=(self.lower / self.scale,
                                                  self.upper / self.scale),
                            x_scale=1.0, diff_step=2e-2, max_nfev=max_nfev)
        return np.clip(res.x * self.scale, self.lower, self.upper)


def _wall_touched(rep: Reproduction) -> bool:
    """Does any state of the experiments load a plate opening's wall (or a pocket's
    bottom: either is a ``carpal-<plate>`` contact)?"""
    states = [*rep.cone.active_contacts, rep.single.active_contacts,
              rep.double.active_contacts, *rep.sweep.active_contacts]
    return any(name.startswith("carpal-") for a in states for name in a)


def profile(problem: Problem, x: np.ndarray, cost: float, max_nfev: int, say
            ) -> dict[str, dict]:
    """Profile of every free parameter around the minimum ``x`` (cost ``cost``).

    Each parameter is stepped by its profile step (:data:`BOUNDS`) in both directions,
    the others re-fitted from the previous step, until the cost exceeds ``cost + 1``
    (σ = one tolerance) or a bound is reached (at most :data:`_PROFILE_STEPS` steps).
    Returns per parameter the interval ``[lo, hi]`` where the profile stays within
    ``cost + 1`` (linear interpolation at the crossing; the last point reached when it
    is not crossed, flagged as open), the points, whether
    the profile found a lower cost, and the verdicts that flip inside the interval,
    along the profile and moving the parameter alone.
    """
    out = {}
    _r0, rep0 = problem.run(x)
    v0 = verdicts_of(rep0) if rep0 is not None else {}
    for j, name in enumerate(problem.free):
        lo_b, hi_b, _scale, step = BOUNDS[name]
        others = tuple(n for n in problem.free if n != name)
        points = [(float(x[j]), cost, v0, rep0.values if rep0 else None)]
        ends, closed = {}, {}
        for sign in (-1.0, 1.0):
            xo = np.array([x[i] for i, n in enumerate(problem.free) if n != name])
            prev_val, prev_cost = float(x[j]), cost
            ends[sign], closed[sign] = prev_val, False
            for k in range(1, _PROFILE_STEPS + 1):
                val = float(x[j]) + sign * k * step
                if not lo_b <= val <= hi_b:
                    break
                sub = Problem(problem.base, problem.reading, others,
                              {**problem.held, name: val})
                xo = sub.fit(xo, max_nfev) if others else xo
                r, rep = sub.run(xo)
                c = float(r @ r)
                points.append((val, c, verdicts_of(rep) if rep else {},
                               rep.values if rep else None))
                if c > cost + 1.0:
                    f = (cost + 1.0 - prev_cost) / (c - prev_cost)
                    ends[sign], closed[sign] = prev_val + f * (val - prev_val), True
                    break
                prev_val, prev_cost = val, c
                ends[sign] = val
        lo, hi = ends[-1.0], ends[1.0]
        inside = [p for p in points if lo <= p[0] <= hi]
        flips_profile = sorted({k for p in inside for k, ok in p[2].items()
                                if k in v0 and ok != v0[k]})
        alone = {}
        for end in (lo, hi):
            xa = x.copy()
            xa[j] = end
            _r, rep = problem.run(xa)
            alone[end] = verdicts_of(rep) if rep else {}
        flips_alone = sorted({k for va in alone.values() for k, ok in va.items()
                              if k in v0 and ok != v0[k]})
        best = min(p[1] for p in points)
        # An end that is not "closed" is the last point reached (a bound or the step
        # budget) with the cost still within 1: the interval is at least that wide.
        out[name] = {"value": float(x[j]), "lo": lo, "hi": hi,
                     "lo_closed": closed[-1.0], "hi_closed": closed[1.0],
                     "lower_cost_found": best < cost - 1e-9,
                     "flips_along_profile": flips_profile, "flips_moving_alone": flips_alone,
                     "points": [{"value": p[0], "cost": p[1],
                                 "radial_10_N_per_m": (p[3] or {}).get("radial_10_N_per_m"),
                                 "met": sum(p[2].values())} for p in sorted(points)]}
        say(f"{problem.reading} profile {name}: [{lo:.6g}, {hi:.6g}] around {x[j]:.6g}; "
            f"flips {flips_profile or 'none'} / alone {flips_alone or 'none'}")
    return out


def identify(base: dict, reading: str, starts: int, seed: int, say,
             start: dict[str, float] | None = None, max_nfev: int = 12,
             fit: bool = True, profiles: bool = True, profile_nfev: int = 6,
             generations: int = 0, popsize: int = 10) -> dict:
    """Identify one reading: the starts, the global search, the least squares, the
    screen and the profiles.

    Parameters
    ----------
    base : dict
        The wrist document supplying what Table 2 does not touch.
    reading : str
        A key of :data:`READINGS`.
    starts, seed : int
        Random starts and the seed of the starts and the global search.
    say : callable
        Progress lines (stderr).
    start : dict, optional
        A start besides the random ones, SI values by parameter name.
    max_nfev, profile_nfev : int
        Function evaluations of the least squares and of each profile point's re-fit.
    fit, profiles : bool
        False: evaluate at the best start only / no profiles.
    generations, popsize : int
        Of the differential evolution (0 generations: none).

    Returns
    -------
    dict
        The fit's JSON record (parameters in SI units, residuals in tolerances).
    """
    problem = Problem(base, reading, READINGS[reading][2])
    rng = np.random.default_rng(seed)
    best = None
    if start is not None:
        x = np.array([start[n] for n in problem.free])
        r, _ = problem.run(x)
        best = (float(r @ r), x)
        say(f"{reading} given start: cost {best[0]:.1f}")
    for i in range(starts if fit else 0):
        x = problem.lower + rng.uniform(size=len(problem.free)) * (problem.upper
                                                                   - problem.lower)
        r, _ = problem.run(x)
        cost = float(r @ r)
        say(f"{reading} start {i}: cost {cost:.1f}")
        if best is None or cost < best[0]:
            best = (cost, x)
    if fit and generations > 0:
        # A global search first: the cost is piecewise (contacts, the ROM's bisection,
        # the shape verdicts), so a local method stays in the basin it starts in.
        lo, hi = problem.lower / problem.scale, problem.upper / problem.scale

        def cost_of(z: np.ndarray) -> float:
            r = problem.fun(z)
            return float(r @ r)

        de = differential_evolution(cost_of, list(zip(lo, hi, strict=True)), seed=seed,
                                    maxiter=generations, popsize=popsize, polish=False,
                                    tol=0.0, init="sobol",
                                    x0=None if best is None else best[1] / problem.scale)
        say(f"{reading} global search: cost {de.fun:.2f} after {de.nfev} evaluations")
        if best is None or de.fun < best[0]:
            best = (float(de.fun), np.clip(de.x * problem.scale, problem.lower,
                                           problem.upper))
    if best is None:
        raise ValueError("--no-fit needs a start (--start, or the current wrist.yaml)")
    t0 = time.perf_counter()
    x = problem.fit(best[1], max_nfev) if fit else best[1]
    r, rep = problem.run(x)
    cost = float(r @ r)
    z = x / problem.scale
    J = jacobian(problem.fun, z, r, problem.upper / problem.scale, step=2e-2)
    accepted, rejected = screen(J, list(problem.free), 0.05)
    # The screen speaks of calibration poses; here the data are the paper's numbers.
    rejected = {j: why.replace("the poses", "the paper's numbers").replace(
        "recorded poses", "paper's numbers") for j, why in rejected.items()}
    std = standard_uncertainties(J, 1.0) * problem.scale
    prof = profile(problem, x, cost, profile_nfev, say) if profiles else None
    verdicts = verdicts_of(rep) if rep is not None else {}
    caps = None if rep is None else {"single": bool(np.any(rep.single.capped)),
                                     "double": bool(np.any(rep.double.capped))}
    return {
        "section": reading,
        "free": list(problem.free),
        "opening_diameter_m": READINGS[reading][1],
        "parameters": problem.params(x),
        "std": dict(zip(problem.free, std.tolist(), strict=True)),
        "profile": prof,
        "identifiable": [problem.free[j] for j in accepted],
        "not_identifiable": {problem.free[j]: why for j, why in rejected.items()},
        "cost": cost,
        "residuals_in_tolerances": dict(zip(RESIDUAL_KEYS, r.tolist(), strict=True)),
        "values": rep.values if rep is not None else None,
        "verdicts": verdicts,
        "met": sum(verdicts.values()),
        "judged": len(verdicts),
        "neutral_contacts": [list(a) for a in rep.sweep.active_contacts] if rep else None,
        "wall_or_bottom_touched": _wall_touched(rep) if rep else None,
        "cap_reached_at_limits": caps,
        "fit_s": time.perf_counter() - t0,
        # Normalised sensitivity: change of each target (in tolerances) per scale step.
        "sensitivity": {problem.free[j]: dict(zip(RESIDUAL_KEYS, J[:, j].tolist(),
                                                  strict=True))
                        for j in range(len(problem.free))},
    }


def radial_reach(base: dict, reading: str, say, max_nfev: int = 20) -> dict:
    """How far the reading's parameters can raise the radial stiffness at 10 mm with no
    contact resting at neutral: a least-squares fit of the two radial-at-10-mm rows
    (0.1 N and 1 N) and the no-resting-contact constraint alone, from the corners of
    the parameter box' midplanes."""
    keys = ("radial_10_N_per_m", "radial_10_1N_N_per_m")
    idx = [RESIDUAL_KEYS.index(k) for k in (*keys, "neutral_contacts")]

    problem = Problem(base, reading, READINGS[reading][2])

    def sub(z: np.ndarray) -> np.ndarray:
        return problem.fun(z)[idx]

    best = None
    rng = np.random.default_rng(5)
    for _ in range(6):
        z0 = (problem.lower + rng.uniform(size=len(problem.free))
              * (problem.upper - problem.lower)) / problem.scale
        res = least_squares(sub, z0, bounds=(problem.lower / problem.scale,
                                             problem.upper / problem.scale),
                            diff_step=2e-2, max_nfev=max_nfev)
        x = np.clip(res.x * problem.scale, problem.lower, problem.upper)
        r, rep = problem.run(x)
        if rep is None or r[RESIDUAL_KEYS.index("neutral_contacts")] > 0.0:
            continue
        k10 = min(rep.values[k] for k in keys)
        if best is None or k10 > best[0]:
            best = (k10, x, rep)
    if best is None:
        return {"reading": reading, "radial_10_N_per_m": None}
    k10, x, rep = best
    say(f"{reading}: radial at 10 mm reaches {k10:.0f} N/m without a resting contact")
    return {"reading": reading, "radial_10_N_per_m": k10, "parameters": problem.params(x),
            "met": sum(verdicts_of(rep).values()),
            "values": {k: rep.values[k] for k in (*keys, "axial_10_N_per_m",
                                                   "radial_35_N_per_m", "single_limit_deg")}}


def unstated_of(doc: dict) -> tuple[str, dict[str, float]]:
    """The reading and unstated parameters of a Table 2 document (e.g. the default
    ``wrist.yaml``)."""
    if not doc.get("contact"):
        raise ValueError("the configuration has no contact section: not a Table 2 model")
    c = doc["contact"]
    el = {e["name"]: e for e in doc["elements"]}
    palm = c["plates"]["palm"]
    opening = float(palm.get("opening_diameter_m", 0.0))
    if c["section"] == "square":
        reading = "square"
    elif float(palm["width_m"]) > 1.2 * 0.05:  # plates through the corner nodes
        reading = "corners"
    else:
        reading = "round-open" if opening else "round"
    cap = el["q1"].get("max_tension_N")
    params = {"tendon_stiffness_N_per_m": float(el["q1"]["stiffness_N_per_m"]),
              "spring_free_length_m": float(el["q5"]["rest_length_m"]),
              "carpal_node_height_m": float(doc["nodes"]["N13"]["position_m"][2]),
              "node_inset_m": float(palm["node_inset_m"]),
              "max_tension_N": BOUNDS["max_tension_N"][1] if cap is None else float(cap)}
    return reading, {k: v for k, v in params.items() if k in READINGS[reading][2]}


def _num(x: float) -> str:
    """Six significant digits that YAML 1.1 reads back as a float (``1.0e+06``)."""
    t = f"{0.0 if abs(x) < 1e-12 else x:.6g}"
    return t.replace("e", ".0e") if "e" in t and "." not in t else t


def _vec(v) -> str:
    return "[" + ", ".join(_num(float(c)) for c in v) + "]"


DEFAULT_CONFIG = Path(__file__).resolve().parents[1] / "config" / "wrist.yaml"


def _unc(fit: dict, name: str, factor: float, unit: str) -> str:
    """A parameter's uncertainty as a comment: the profile interval (σ = one tolerance)
    when there is one, else the linearised standard uncertainty."""
    prof = (fit.get("profile") or {}).get(name)
    if prof is None:
        return f"± {fit['std'][name] * factor:.2g} {unit}, linearised"
    lo, hi = (prof["lo"] - prof["value"]) * factor, (prof["hi"] - prof["value"]) * factor
    lo_t = f"{lo:+.2g}" if prof["lo_closed"] else f"<= {lo:+.2g}"
    hi_t = f"{hi:+.2g}" if prof["hi_closed"] else f">= {hi:+.2g}"
    return f"{lo_t}/{hi_t} {unit}, profile"


_READING_TEXT = {
    "round": "Table 2's w, w_c read as diameters, nodes on the rims, the carpal's end in a "
             "pocket of each plate",
    "round-open": "Table 2's w, w_c read as diameters, nodes on the rims, the plates "
                  "annular (through-openings, no pocket bottom)",
    "square": "Table 2's w, w_c read as square sides, nodes on the corners",
    "corners": "the corners reading of Table 2: tendon nodes on the corners of the w "
               "square, carpal nodes on the corners of its w_c x w_c x h_c box, round "
               "plates through the nodes with through-openings (no pocket bottom)",
}


def write_config(path: Path, base: dict, fit: dict, others: list[dict] | None = None
                 ) -> None:
    """Write an identified Table 2 configuration with a provenance comment per value.

    This is how ``config/wrist.yaml``, the default mechanism, is made: edit the
    comments here, then ``python tools/identify_paper.py --no-fit --write-config``.
    ``others``: the other readings' fits, named in the header with their counts.
    """
    reading = fit["section"]
    p = unstated(reading, fit["parameters"])
    doc = table2_document(base, p)
    corners = reading == "corners"
    R, rc = p.node_radii_m()
    ident = "identified by tools/identify_paper.py from"
    v = fit["values"] or {}
    cap = p.max_tension_N
    lines = [
        "# wristctl mechanism: the 3-motor suspended-tubercle tensegrity wrist of the paper,",
        "# its Table 2 with the parameters the paper does not state identified from section",
        "# 4's NTRT results (the stiffness labels of 4.3 read as N/cm, each stiffness under a",
        "# 0.1 N and a 1 N test load, no contact resting at neutral in any stiffness state) by",
        "# tools/identify_paper.py, which writes this file: do not edit the values by hand,",
        "# re-run the tool.  The 9.5 mm sag of section 5.2 is the prototype's and is not",
        "# fitted here (config/plants/prototype.yaml).  Every value carries its provenance:",
        "# paper (Table 2 or a section), identified (from which numbers, with the interval",
        "# of its profile, each target's tolerance as σ), or assumed (docs/configuration.md",
        "# lists them); `wristctl paper` compares this model with the paper (docs/paper.md).",
        *textwrap.wrap(f"Reading ({reading}): {_READING_TEXT[reading]}.", 86,
                       initial_indent="# ", subsequent_indent="# "),
        f"# It meets {fit.get('met', '?')} of the {fit.get('judged', '?')} targets `wristctl "
        f"paper` judges (cost {fit['cost']:.2f});",
        *[f"# reading {o['section']}: {o.get('met', '?')} of {o.get('judged', '?')} "
          f"(cost {o['cost']:.2f})" for o in (others or [])],
        "# Calibration (`wristctl calibrate fit`) overlays measured values on top of this file.",
        "#",
        "# SI units throughout: m, kg, N, N/m, N s/m, m/s^2.  Node coordinates are in the",
        "# frame of the body that carries them; see the README's Conventions for the frames.",
        "",
        f"gravity_m_s2: {_vec(doc['gravity_m_s2'])}"
        "   # default mount: joint axis vertical, palm up (NTRT's set-up)",
        "",
        "# assembly_*: the pose each body has when assembled at neutral; the statics solver",
        "# starts from it when no warm start is given.  The forearm is the world frame.",
        "bodies:",
    ]
    if v:
        lines.insert(lines.index("#"), f"# At these values: cone {v['cone_deflection_deg']:.4g} "
                     f"deg, limits {v['single_limit_deg']:.4g} / {v['double_limit_deg']:.4g} "
                     f"deg, sag {v['sag_mm']:.4g} mm (all: wristctl paper).")
    notes = {"forearm": "assumed; a fixed body's mass does not enter the statics",
             "carpal": "Table 2, m_c", "palm": "Table 2, m_p"}
    com_note = {"forearm": "plate centre: node inset - h/2 (Table 2 h, identified inset)",
                "carpal": "its centre (symmetric body)",
                "palm": "plate centre: h/2 - node inset (Table 2 h, identified inset)"}
    for name, b in doc["bodies"].items():
        lines += [f"  {name}:",
                  f"    fixed: {str(b['fixed']).lower()}",
                  f"    mass_kg: {_num(b['mass_kg'])}   # {notes[name]}",
                  f"    com_m: {_vec(b['com_m'])}   # {com_note[name]}",
                  f"    assembly_position_m: {_vec(b['assembly_position_m'])}"
                  "   # solver cold start (any nearby pose)",
                  f"    assembly_quaternion_wxyz: {_vec(b['assembly_quaternion_wxyz'])}"]
    where = "corners" if reading in ("square", "corners") else "rims"
    lines += [
        "",
        f"# Tendon nodes on the plates' {where}: N1 +y, N2 -x, N3 -y, N4 +x (forearm) and",
        "# N5..N8 above them on the palm, in each plate's node plane.  Carpal nodes at 45,",
        "# 135, 225, 315 deg: N9..N12 below its centre, N13..N16 above (paper Fig. 3 topology).",
        "nodes:",
    ]
    root2 = "" if reading in ("round", "round-open") else " x sqrt 2"
    for name, n in doc["nodes"].items():
        i = int(name[1:])
        if i <= 8:
            note = f"radius {R * 1e3:.4g} mm = w/2{root2} (Table 2)"
        elif corners:
            note = (f"radius {rc * 1e3:.4g} mm = w_c/2{root2}, height h_c/2: a corner of the "
                    "carpal's box (Table 2)")
        else:
            note = (f"radius {rc * 1e3:.4g} mm = w_c/2{root2}"
                    f" (Table 2); height {ident} the stiffness "
                    f"({_unc(fit, 'carpal_node_height_m', 1e3, 'mm')})")
        lines.append(f"  {name}: {{body: {n['body']}, position_m: {_vec(n['position_m'])}}}"
                     f"   # {note}")
    lines += [
        "",
        "# q1..q4: active tendons, forearm node to the palm node above it; the rest length is",
        "# the neutral q_n and is what the motors change.  q5..q12: forearm node to the two",
        "# lower carpal nodes 45 deg either side of it; q13..q20: palm node to the two upper",
        "# carpal nodes likewise.  damping is for dynamics only.",
    ]
    if cap is not None:
        lines += [
            "# max_tension_N: NTRT's actuator stops shortening a tendon at this tension and",
            f"# pays out above it (statics.md, Tension cap); {ident} the limits",
            f"# ({_unc(fit, 'max_tension_N', 1.0, 'N')}; NTRT's default is 10 N, assumed units).",
        ]
    lines.append("elements:")
    for e in doc["elements"]:
        if e["kind"] == "tendon":
            note = (f"stiffness {ident} the axial stiffness "
                    f"({_unc(fit, 'tendon_stiffness_N_per_m', 1.0, 'N/m')}); rest length q_n "
                    "(Table 2)")
        else:
            note = (f"S and C (Table 2); free length {ident} the radial stiffness "
                    f"({_unc(fit, 'spring_free_length_m', 1e3, 'mm')})")
        extra = (f", damping_N_s_per_m: {_num(e['damping_N_s_per_m'])}"
                 if "damping_N_s_per_m" in e else "")
        if "max_tension_N" in e:
            extra += f", max_tension_N: {_num(e['max_tension_N'])}"
        lines.append(
            f"  - {{name: {e['name']}, kind: {e['kind']}, nodes: [{', '.join(e['nodes'])}], "
            f"stiffness_N_per_m: {_num(e['stiffness_N_per_m'])}, "
            f"rest_length_m: {_num(e['rest_length_m'])}, "
            f"tension_only: {str(e.get('tension_only', True)).lower()}{extra}}}   # {note}")
    c = doc["contact"]
    section_text = "diameters" if c["section"] == "round" else "square sides"
    lines += [
        "",
        "# Body shapes for contact (statics/contact.py): Table 2's plates and carpal.",
        "contact:",
        f"  stiffness_N_per_m: {_num(c['stiffness_N_per_m'])}   # assumed penalty: "
        "penetration = force / 1e6 N/m",
        f"  section: {c['section']}   # widths are {section_text}",
        f"  rim_points: {c['rim_points']}   # assumed outline sampling",
        "  plates:",
    ]
    for name, pl in c["plates"].items():
        width = ("round through the corner nodes: w x sqrt 2 (Table 2 w)" if corners
                 else "w: Table 2")
        opening = ""
        if pl.get("opening_diameter_m"):
            opening = f", opening_diameter_m: {_num(pl['opening_diameter_m'])}"
            width += ("; through-opening assumed (annular parts, paper 5.1; no experiment "
                      "loads its wall)")
        lines.append(
            f"    {name}: {{width_m: {_num(pl['width_m'])}, "
            f"thickness_m: {_num(pl['thickness_m'])}, "
            f"node_inset_m: {_num(pl['node_inset_m'])}, facing: {pl['facing']}, "
            f"corner_angle_deg: {_num(pl['corner_angle_deg'])}{opening}}}   # {width}; h: "
            f"Table 2; inset {ident} the limits and the ROM "
            f"({_unc(fit, 'node_inset_m', 1e3, 'mm')})")
    ca = c["carpal"]
    lines.append(
        f"  carpal: {{body: {ca['body']}, width_m: {_num(ca['width_m'])}, "
        f"height_m: {_num(ca['height_m'])}, corner_angle_deg: {_num(ca['corner_angle_deg'])}}}"
        + ("   # round through the box's corners: w_c x sqrt 2; h_c: Table 2" if corners
           else "   # w_c, h_c: Table 2"))
    t = doc["transmission"]
    caps = t["capstans"]
    corr = t["corrections"]
    lim = doc["limits"]
    sol = doc["solver"]
    lines += [
        "",
        "# Joint-side transmission (paper section 5.1, Fig. 11).  The motor-side units (gear",
        "# ratio, screw lead, sign, zero offset) are per drive in motors.yaml, whose ranges",
        "# are derived from this model's workspace (see its comment).",
        "transmission:",
        f"  capstan_radius_m: {_num(t['capstan_radius_m'])}"
        "   # assumed (not stated in the paper)",
        f"  pulley_ratio: {_num(t['pulley_ratio'])}"
        "   # paper 5.1, Fig. 11(b): movable pulley, nut travel d shortens each tendon by 2 d",
        "  # A positive capstan angle shortens the first tendon and lengthens the second, so a",
        "  # positive M1 tilts the palm positively about +x and a positive M2 about +y.",
        "  capstans:",
        *[f"    {m}: [{', '.join(q)}]   # paper 5.1: antagonistic pair on one capstan"
          for m, q in caps.items()],
        "  screw:",
        *[f"    {m}: [{', '.join(q)}]   # paper 5.1: positive nut travel shortens all four"
          for m, q in t["screw"].items()],
        "  # What `wristctl calibrate fit` measures per motor: gain scales the motor's nominal",
        "  # effect on its tendons (effective capstan radius, pulley ratio); zero_offset is the",
        "  # joint coordinate [rad | m] at which the tendons have the rest lengths above.",
        "  corrections:   # nominal (no calibration); a calibration overlay replaces them",
    ]
    for m, cv in corr.items():
        items = ", ".join(f"{k}: {_num(float(x))}" for k, x in cv.items())
        lines.append(f"    {m}: {{{items}}}")
    lines += [
        "",
        "limits:",
        f"  min_remaining_tendon_length_m: {_num(lim['min_remaining_tendon_length_m'])}"
        "   # paper 5.2(d): keep 3 mm so palm and forearm never touch",
        f"  tension_min_N: {_num(lim['tension_min_N'])}"
        "   # assumed: no tendon may go slack while the joint is driven",
        f"  tension_max_N: {_num(lim['tension_max_N'])}"
        "   # assumed: rope and printed anchors",
        "",
        "solver:   # numerical settings (not physics)",
        f"  force_tolerance_N: {_num(sol['force_tolerance_N'])}",
        f"  moment_tolerance_Nm: {_num(sol['moment_tolerance_Nm'])}",
        f"  max_iterations: {sol['max_iterations']}",
        "",
    ]
    path.write_text("\n".join(lines))


def _fmt_profile(fit: dict, name: str) -> str:
    prof = (fit.get("profile") or {}).get(name)
    x = fit["parameters"][name]
    if prof is None:
        return f"{x:.5g} ± {fit['std'][name]:.3g}"
    lo = ("" if prof["lo_closed"] else "<=") + f"{prof['lo']:.5g}"
    hi = ("" if prof["hi_closed"] else ">=") + f"{prof['hi']:.5g}"
    return f"{x:.5g} [{lo}, {hi}]"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=4, help="random starts per reading")
    ap.add_argument("--seed", type=int, default=12)
    ap.add_argument("--sections", nargs="+", default=["round", "round-open", "corners"],
                    choices=sorted(READINGS), metavar="READING",
                    help=f"readings to identify (of {', '.join(READINGS)})")
    ap.add_argument("--start", nargs="+", metavar="NAME=VALUE",
                    help="start from these values (SI) as well as the random starts")
    ap.add_argument("--generations", type=int, default=30,
                    help="generations of the global search (differential evolution, "
                         "default 30; 0: random starts and the least squares only)")
    ap.add_argument("--popsize", type=int, default=10,
                    help="population per free parameter of the global search (default 10)")
    ap.add_argument("--max-nfev", type=int, default=12,
                    help="least-squares function evaluations (default 12)")
    ap.add_argument("--profile-nfev", type=int, default=6,
                    help="function evaluations of each profile point's re-fit (default 6)")
    ap.add_argument("--no-profile", action="store_true",
                    help="no profiles (linearised uncertainties only)")
    ap.add_argument("--out", type=Path, default=Path("bench-results/identify_paper.json"))
    ap.add_argument("--write-config", type=Path, metavar="FILE", nargs="?",
                    const=DEFAULT_CONFIG,
                    help="write the --default reading's configuration with provenance "
                         "comments (default FILE: config/wrist.yaml, the default mechanism)")
    ap.add_argument("--default", choices=sorted(READINGS), metavar="READING",
                    help="the reading --write-config writes (default: the one meeting the "
                         "most targets, then the lowest cost)")
    ap.add_argument("--write-readings", type=Path, metavar="DIR",
                    help="write every identified reading to DIR/wrist_<reading>.yaml")
    ap.add_argument("--radial-reach", action="store_true",
                    help="also search each reading for the highest radial stiffness at "
                         "10 mm without a resting contact")
    ap.add_argument("--from", dest="from_json", type=Path, metavar="JSON",
                    help="no identification: write the configurations (--write-config, "
                         "--write-readings) from the fits of an earlier run's JSON")
    ap.add_argument("--no-fit", action="store_true",
                    help="no search, no least squares: evaluate and render at --start or "
                         "at the current wrist.yaml's parameters")
    args = ap.parse_args(argv)
    base = dict(load_wrist_config().raw)
    start: dict[str, float] | None = None
    if args.start:
        start = {}
        for item in args.start:
            name, _, value = item.partition("=")
            if name not in BOUNDS:
                ap.error(f"--start: unknown parameter {name!r}; choose from {list(BOUNDS)}")
            try:
                start[name] = float(value)
            except ValueError:
                ap.error(f"--start {item}: expected NAME=NUMBER")
    if args.no_fit and start is None:
        reading, start = unstated_of(base)
        args.sections = [reading]

    def say(msg: str) -> None:
        print(f"... {msg}", file=sys.stderr, flush=True)

    fits = []
    if args.from_json is not None:
        fits = json.loads(args.from_json.read_text(encoding="utf-8"))["fits"]
        args.sections = []
    for reading in args.sections:
        st = None
        if start is not None:
            free = READINGS[reading][2]
            missing = [n for n in free if n not in start]
            if missing:
                ap.error(f"--start for {reading} needs {missing}")
            st = {n: start[n] for n in free}
        if st is None and not args.no_fit:
            st = STARTS[reading]
        fits.append(identify(base, reading, args.starts, args.seed, say, st, args.max_nfev,
                             fit=not args.no_fit, profiles=not args.no_profile,
                             profile_nfev=args.profile_nfev, generations=args.generations,
                             popsize=args.popsize))
    fits.sort(key=lambda f: (-f["met"], f["cost"]))
    for f in fits:
        print(f"\n{f['section']}: cost {f['cost']:.2f}, {f['met']} of {f['judged']} met; "
              f"resting contacts at neutral: "
              f"{sum(1 for a in (f['neutral_contacts'] or []) if a)}; "
              f"identifiable {f['identifiable']}; not: {f['not_identifiable'] or 'none'}")
        for n in f["free"]:
            prof = (f["profile"] or {}).get(n, {})
            print(f"  {n:26s} {_fmt_profile(f, n):40s} flips "
                  f"{prof.get('flips_along_profile', '-')} alone "
                  f"{prof.get('flips_moving_alone', '-')}")
        print(f"  {'target':26s} {'paper':>10s} {'model':>10s} {'resid/tol':>10s}")
        for t in JUDGED:
            val = f["values"][t.key] if f["values"] else math.nan
            print(f"  {t.key:26s} {t.paper:10.4g} {val:10.4g} "
                  f"{f['residuals_in_tolerances'][t.key]:10.2f}")
    reach = ([radial_reach(base, f["section"], say) for f in fits] if args.radial_reach
             else None)
    if args.from_json is not None:
        _write(args, ap, base, fits)
        return 0
    doc = {"tool": "identify_paper", "python": platform.python_version(),
           "bounds": {k: list(v) for k, v in BOUNDS.items()}, "readings": {
               k: {"section": v[0], "opening_diameter_m": v[1], "free": list(v[2])}
               for k, v in READINGS.items()},
           "fits": fits, "radial_reach": reach, "default": dataclasses.asdict(Unstated())}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=2, allow_nan=True))
    print(f"\nwritten {args.out}")
    _write(args, ap, base, fits)
    return 0


def _write(args: argparse.Namespace, ap: argparse.ArgumentParser, base: dict,
           fits: list[dict]) -> None:
    """--write-config and --write-readings."""
    if args.write_config:
        chosen = fits[0] if args.default is None else next(
            (f for f in fits if f["section"] == args.default), None)
        if chosen is None:
            ap.error(f"--default {args.default} was not identified (--sections)")
        write_config(args.write_config, base, chosen, [f for f in fits if f is not chosen])
        print(f"configuration written to {args.write_config}")
    if args.write_readings:
        args.write_readings.mkdir(parents=True, exist_ok=True)
        for f in fits:
            path = args.write_readings / f"wrist_{f['section']}.yaml"
            write_config(path, base, f, [o for o in fits if o is not f])
            print(f"reading {f['section']} written to {path}")


if __name__ == "__main__":
    raise SystemExit(main())
