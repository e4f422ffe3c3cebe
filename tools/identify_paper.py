#!/usr/bin/env python3
"""Identify the parameters the paper does not state from the numbers it reports.

The "measurements" are the targets of :mod:`wristctl.paper` (section 4's NTRT results
with the stiffness read as N/cm, and the rig's 9.5 mm sag); the model is Table 2 plus
the unstated parameters of :class:`wristctl.paper.Unstated` (tendon stiffness, spring
free length, carpal node height, node inset in the plates; Table 2's w read as
diameters or as square sides).  For each reading: a seeded random start sample, then
``scipy.optimize.least_squares`` from the best start with the statics in the loop
(every experiment re-run per evaluation), residuals in units of each target's
tolerance.  Identifiability with the calibration machinery: the greedy column screen
of :func:`wristctl.calibration.fit.screen` and the standard uncertainties
``sqrt(diag((JᵀJ)⁻¹))`` (residuals in tolerance units, so σ = 1 tolerance).

The identified model is the default mechanism: ``--write-config`` (no argument)
rewrites ``config/wrist.yaml``, the one source of these values, with a provenance
comment per value.  ``--no-fit`` skips the search and the least squares and re-renders
the configuration (values, uncertainties, identifiability) at the parameters of the
current ``wrist.yaml`` (or ``--start``), e.g. after editing the comments here.

Usage: ``python tools/identify_paper.py [--starts N] [--out FILE] [--write-config [FILE]]
[--no-fit]``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from wristctl.calibration.identifiability import jacobian, screen, standard_uncertainties
from wristctl.config.wrist import load_wrist_config
from wristctl.errors import WristError
from wristctl.paper import TARGETS, Unstated, reproduce, table2_document, table2_model

FREE = ("tendon_stiffness_N_per_m", "spring_free_length_m", "carpal_node_height_m",
        "node_inset_m")
LOWER = np.array([200.0, 0.004, 0.015, 0.0])
UPPER = np.array([3000.0, 0.028, 0.030, 0.016])
SCALE = np.array([500.0, 0.005, 0.005, 0.003])
JUDGED = [t for t in TARGETS if t.tolerance is not None]
_MISS = 10.0  # residual of an experiment that does not run / a NaN (out of range)


def residuals_of(values: dict[str, float]) -> np.ndarray:
    """Target residuals in units of each tolerance (NaN → a fixed large miss)."""
    out = []
    for t in JUDGED:
        v = values[t.key]
        tol = t.tolerance * abs(t.paper) if t.relative else t.tolerance
        out.append((v - t.paper) / tol if math.isfinite(v) else _MISS)
    out.append(0.0 if values["double_limit_deg"] > values["single_limit_deg"] else 1.0)
    return np.clip(np.array(out), -1e3, 1e3)


def evaluate(base: dict, section: str, x: np.ndarray) -> tuple[np.ndarray, dict | None]:
    p = Unstated(section, *(float(v) for v in x))
    try:
        values = reproduce(table2_model(base, p)).values
    except (WristError, ValueError):
        return np.full(len(JUDGED) + 1, _MISS), None
    return residuals_of(values), values


def unstated_of(doc: dict) -> Unstated:
    """The unstated parameters of a Table 2 document (e.g. the default ``wrist.yaml``)."""
    if not doc.get("contact"):
        raise ValueError("the configuration has no contact section: not a Table 2 model")
    el = {e["name"]: e for e in doc["elements"]}
    return Unstated(doc["contact"]["section"], float(el["q1"]["stiffness_N_per_m"]),
                    float(el["q5"]["rest_length_m"]),
                    float(doc["nodes"]["N13"]["position_m"][2]),
                    float(doc["contact"]["plates"]["palm"]["node_inset_m"]),
                    float(doc["contact"]["stiffness_N_per_m"]))


def identify(base: dict, section: str, starts: int, seed: int, say,
             start: np.ndarray | None = None, max_nfev: int = 12,
             fit: bool = True) -> dict:
    rng = np.random.default_rng(seed)
    best = None
    if start is not None:
        r, _ = evaluate(base, section, start)
        best = (float(r @ r), start)
        say(f"{section} given start: cost {best[0]:.1f}")
    for i in range(starts if fit else 0):
        x = LOWER + rng.uniform(size=LOWER.size) * (UPPER - LOWER)
        r, _ = evaluate(base, section, x)
        cost = float(r @ r)
        say(f"{section} start {i}: cost {cost:.1f}")
        if best is None or cost < best[0]:
            best = (cost, x)
    if best is None:
        raise ValueError("--no-fit needs a start (--start, or the current wrist.yaml)")
    z0 = best[1] / SCALE

    def fun(z: np.ndarray) -> np.ndarray:
        return evaluate(base, section, np.clip(z * SCALE, LOWER, UPPER))[0]

    t0 = time.perf_counter()
    if fit:
        res = least_squares(fun, z0, bounds=(LOWER / SCALE, UPPER / SCALE), x_scale=1.0,
                            diff_step=2e-2, max_nfev=max_nfev)
        z, nfev = res.x, int(res.nfev)
    else:
        z, nfev = z0, 1
    x = np.clip(z * SCALE, LOWER, UPPER)
    r, values = evaluate(base, section, x)
    J = jacobian(fun, z, r, UPPER / SCALE, step=2e-2)
    accepted, rejected = screen(J, list(FREE), 0.05)
    # The screen speaks of calibration poses; here the data are the paper's numbers.
    rejected = {j: why.replace("the poses", "the paper's numbers").replace(
        "recorded poses", "paper's numbers") for j, why in rejected.items()}
    std = standard_uncertainties(J, 1.0) * SCALE
    return {
        "section": section,
        "parameters": dict(zip(FREE, x.tolist(), strict=True)),
        "std": dict(zip(FREE, std.tolist(), strict=True)),
        "identifiable": [FREE[j] for j in accepted],
        "not_identifiable": {FREE[j]: why for j, why in rejected.items()},
        "cost": float(r @ r),
        "residuals_in_tolerances": dict(zip([t.key for t in JUDGED] + ["double_above_single"],
                                            r.tolist(), strict=True)),
        "values": values,
        "evaluations": nfev,
        "fit_s": time.perf_counter() - t0,
        # Normalised sensitivity: change of each target (in tolerances) per scale step.
        "sensitivity": {FREE[j]: dict(zip([t.key for t in JUDGED] + ["double_above_single"],
                                          J[:, j].tolist(), strict=True))
                        for j in range(len(FREE))},
    }


def _num(x: float) -> str:
    """Six significant digits that YAML 1.1 reads back as a float (``1.0e+06``)."""
    t = f"{0.0 if abs(x) < 1e-12 else x:.6g}"
    return t.replace("e", ".0e") if "e" in t and "." not in t else t


def _vec(v) -> str:
    return "[" + ", ".join(_num(float(c)) for c in v) + "]"


DEFAULT_CONFIG = Path(__file__).resolve().parents[1] / "config" / "wrist.yaml"


def write_config(path: Path, base: dict, fit: dict) -> None:
    """Write the identified Table 2 configuration with a provenance comment per value.

    This is how ``config/wrist.yaml``, the default mechanism, is made: edit the
    comments here, then ``python tools/identify_paper.py --no-fit --write-config``.
    """
    p = Unstated(fit["section"], **fit["parameters"])
    doc = table2_document(base, p)
    std = fit["std"]
    reading = "diameters" if p.section == "round" else "square sides"
    R, rc = p.node_radii_m()
    ident = "identified by tools/identify_paper.py from"
    v = fit["values"] or {}
    lines = [
        "# wristctl default mechanism: the 3-motor suspended-tubercle tensegrity wrist of the",
        "# paper, its Table 2 with the parameters the paper does not state identified from the",
        "# paper's own numbers (section 4's NTRT results with the stiffness labels of 4.3 read",
        "# as N/cm, and the 9.5 mm self-weight sag of section 5.2) by tools/identify_paper.py,",
        "# which writes this file: do not edit the values by hand, re-run the tool.  Every",
        "# value carries its provenance: paper (Table 2 or a section), identified (from which",
        "# numbers, ± a standard uncertainty with each target's tolerance as its σ), or",
        "# assumed (docs/configuration.md lists them); `wristctl paper` compares this model",
        "# with the paper (docs/paper.md).",
        f"# Table 2's w, w_c read as {reading} (section: {p.section}; the other reading fits",
        "# worse, docs/paper.md).  Calibration (`wristctl calibrate fit`) overlays measured",
        "# values on top of this file.",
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
    lines += [
        "",
        "# Tendon nodes on the plates' rims: N1 +y, N2 -x, N3 -y, N4 +x (forearm) and N5..N8",
        "# above them on the palm, in each plate's node plane.  Carpal nodes at 45, 135, 225,",
        "# 315 deg: N9..N12 below its centre, N13..N16 above (paper Fig. 3 topology).",
        "nodes:",
    ]
    for name, n in doc["nodes"].items():
        i = int(name[1:])
        root2 = " x sqrt 2" if p.section == "square" else ""
        if i <= 8:
            note = f"radius {R * 1e3:.4g} mm = w/2{root2} (Table 2)"
        else:
            note = (f"radius {rc * 1e3:.4g} mm = w_c/2{root2}"
                    f" (Table 2); height {ident} the stiffness "
                    f"(± {std['carpal_node_height_m'] * 1e3:.2g} mm)")
        lines.append(f"  {name}: {{body: {n['body']}, position_m: {_vec(n['position_m'])}}}"
                     f"   # {note}")
    lines += [
        "",
        "# q1..q4: active tendons, forearm node to the palm node above it; the rest length is",
        "# the neutral q_n and is what the motors change.  q5..q12: forearm node to the two",
        "# lower carpal nodes 45 deg either side of it; q13..q20: palm node to the two upper",
        "# carpal nodes likewise.  damping is for dynamics only.",
        "elements:",
    ]
    for e in doc["elements"]:
        if e["kind"] == "tendon":
            note = (f"stiffness {ident} axial stiffness and sag (± "
                    f"{std['tendon_stiffness_N_per_m']:.2g} N/m); rest length q_n (Table 2)")
        else:
            note = (f"S and C (Table 2); free length {ident} radial stiffness and sag (± "
                    f"{std['spring_free_length_m'] * 1e3:.2g} mm)")
        extra = (f", damping_N_s_per_m: {_num(e['damping_N_s_per_m'])}"
                 if "damping_N_s_per_m" in e else "")
        lines.append(
            f"  - {{name: {e['name']}, kind: {e['kind']}, nodes: [{', '.join(e['nodes'])}], "
            f"stiffness_N_per_m: {_num(e['stiffness_N_per_m'])}, "
            f"rest_length_m: {_num(e['rest_length_m'])}, "
            f"tension_only: {str(e.get('tension_only', True)).lower()}{extra}}}   # {note}")
    c = doc["contact"]
    lines += [
        "",
        "# Body shapes for contact (statics/contact.py): Table 2's plates and carpal.",
        "contact:",
        f"  stiffness_N_per_m: {_num(c['stiffness_N_per_m'])}   # assumed penalty: "
        "penetration = force / 1e6 N/m",
        f"  section: {c['section']}   # reading of w, w_c ({reading})",
        f"  rim_points: {c['rim_points']}   # assumed outline sampling",
        "  plates:",
    ]
    for name, pl in c["plates"].items():
        lines.append(
            f"    {name}: {{width_m: {_num(pl['width_m'])}, "
            f"thickness_m: {_num(pl['thickness_m'])}, "
            f"node_inset_m: {_num(pl['node_inset_m'])}, facing: {pl['facing']}, "
            f"corner_angle_deg: {_num(pl['corner_angle_deg'])}}}   # w, h: Table 2; inset "
            f"{ident} the limits and the ROM (± {std['node_inset_m'] * 1e3:.2g} mm)")
    ca = c["carpal"]
    lines.append(
        f"  carpal: {{body: {ca['body']}, width_m: {_num(ca['width_m'])}, "
        f"height_m: {_num(ca['height_m'])}, corner_angle_deg: {_num(ca['corner_angle_deg'])}}}"
        "   # w_c, h_c: Table 2")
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
    if v:
        lines.insert(12, f"# At these values: cone {v['cone_deflection_deg']:.4g} deg, limits "
                     f"{v['single_limit_deg']:.4g} / {v['double_limit_deg']:.4g} deg, sag "
                     f"{v['sag_mm']:.4g} mm (all: wristctl paper).")
    path.write_text("\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=12, help="random starts per reading")
    ap.add_argument("--seed", type=int, default=12)
    ap.add_argument("--sections", nargs="+", default=["round", "square"])
    ap.add_argument("--start", nargs=len(FREE), type=float, metavar=FREE,
                    help="start from these values (SI) as well as the random starts")
    ap.add_argument("--max-nfev", type=int, default=12,
                    help="least-squares iterations' function evaluations (default 12)")
    ap.add_argument("--out", type=Path, default=Path("bench-results/identify_paper.json"))
    ap.add_argument("--write-config", type=Path, metavar="FILE", nargs="?",
                    const=DEFAULT_CONFIG,
                    help="write the best reading's configuration with provenance comments "
                         "(default FILE: config/wrist.yaml, the default mechanism)")
    ap.add_argument("--no-fit", action="store_true",
                    help="no search, no least squares: evaluate and render at --start or "
                         "at the current wrist.yaml's parameters")
    args = ap.parse_args(argv)
    base = dict(load_wrist_config().raw)
    if args.no_fit and args.start is None:
        cur = unstated_of(base)
        args.start = [getattr(cur, n) for n in FREE]
        args.sections = [cur.section]

    def say(msg: str) -> None:
        print(f"... {msg}", file=sys.stderr, flush=True)

    start = None if args.start is None else np.array(args.start)
    fits = [identify(base, s, args.starts, args.seed, say, start, args.max_nfev,
                     fit=not args.no_fit) for s in args.sections]
    fits.sort(key=lambda f: f["cost"])
    print(f"{'reading':8s} {'cost':>8s}  " + "  ".join(f"{n:>26s}" for n in FREE))
    for f in fits:
        print(f"{f['section']:8s} {f['cost']:8.2f}  " + "  ".join(
            f"{f['parameters'][n]:13.5g} ± {f['std'][n]:<10.3g}" for n in FREE))
    for f in fits:
        print(f"\n{f['section']}: identifiable {f['identifiable']}; not: "
              f"{f['not_identifiable'] or 'none'}")
        print(f"{'target':26s} {'paper':>10s} {'model':>10s} {'resid/tol':>10s}")
        for t in JUDGED:
            v = f["values"][t.key] if f["values"] else math.nan
            print(f"{t.key:26s} {t.paper:10.4g} {v:10.4g} "
                  f"{f['residuals_in_tolerances'][t.key]:10.2f}")
    doc = {"tool": "identify_paper", "python": platform.python_version(),
           "free": list(FREE), "lower": LOWER.tolist(), "upper": UPPER.tolist(),
           "fits": fits, "default": dataclasses.asdict(Unstated())}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=2, allow_nan=True))
    print(f"\nwritten {args.out}")
    if args.write_config:
        write_config(args.write_config, base, fits[0])
        print(f"configuration written to {args.write_config}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
