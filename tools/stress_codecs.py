"""Stress the CAN codecs at their range edges and the palm-pose effect of quantisation.

Three parts (not a timed test):

1. **ODrive Set_Input_Pos** (0x0C): ``Input_Pos`` float32 round trips of seeded
   positions of every magnitude decade 1e-3…1e4 turns (the largest error per
   decade, absolute and in ULPs); ``Vel_FF`` / ``Torque_FF`` int16 × 0.001 round
   trips of seeded values in range (error ≤ half an LSB) and at the edges: ±32.767,
   −32.768 (int16 min) must encode, values rounding past the edges must raise
   ``ValueError`` (never wrap or clamp), NaN/inf must raise.
2. **MIT** (AK80-9, AK60-6, DM4310 from ``mit_models.yaml``): command round trips of
   every field (16-bit position, 12-bit velocity, kp, kd, torque) at ``lo``, ``hi``,
   one LSB inside, the midpoint and seeded values (error ≤ half an LSB + rounding),
   and values beyond the range (clamped, flagged in ``clamped``, never wrapped).
3. **Palm pose**: seeded motor states inside the motor ranges of ``motors.yaml`` whose
   statics respects every limit; each joint position goes joint → motor turns
   (``MotorSpec.turns_from_joint``) → wire → back, for ODrive float32 (at zero offset and
   at a 1000-turn offset, i.e. after many turns) and for the MIT 16-bit position of
   each model (motor rad = 2π · turns); the quantised rest lengths go through the
   actuation map and a warm-started statics solve, and the palm tilt [deg] and
   position [mm] differences are reported (worst over the states).  A state whose
   motor position lies outside a model's ``±p_max`` is counted as clamped — with the
   screw's 2 mm lead, M3's range is −3…6 turns = −19…38 rad, beyond ±12.5 rad.

    python tools/stress_codecs.py --cases 2000 --seed 1
"""

from __future__ import annotations

import argparse
import json
import math
import struct
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from wristctl.canbus import mit
from wristctl.canbus.odrive import commands, layout
from wristctl.config.motors import TWO_PI, MotorSpec, load_mit_models, load_motors_config
from wristctl.errors import EquilibriumError
from wristctl.kinematics import ActuationMap, load_motor_limits
from wristctl.statics import WristModel

FF_EDGE = 32.767
NODE = 1


def _f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def odrive_position(rng: np.random.Generator, n: int) -> list[dict[str, Any]]:
    """Float32 Input_Pos round trips per magnitude decade [turns]."""
    rows = []
    for e in range(-3, 5):
        x = rng.uniform(10.0 ** e, 10.0 ** (e + 1), n) * rng.choice([-1.0, 1.0], n)
        errs, ulps = [], []
        for v in x.tolist():
            d = commands.decode_set_input_pos(commands.encode_set_input_pos(NODE, v))
            err = abs(d.position_rev - v)
            ulp = math.ulp(np.float32(abs(d.position_rev)))  # float32 spacing there
            errs.append(err)
            ulps.append(err / float(np.spacing(np.float32(abs(d.position_rev)))) if ulp else 0.0)
        rows.append({"decade_turns": [10.0 ** e, 10.0 ** (e + 1)],
                     "max_error_turns": max(errs), "max_error_ulp": max(ulps),
                     "max_error_capstan_rad": max(errs) * TWO_PI,
                     "max_error_screw_m": max(errs) * 0.002})
    return rows


def odrive_feedforward(rng: np.random.Generator, n: int) -> dict[str, Any]:
    """Vel_FF / Torque_FF int16 × 0.001: in-range error and edge behaviour."""
    lsb = layout.FF_SCALE
    worst = 0.0
    for v in rng.uniform(-FF_EDGE, FF_EDGE, n).tolist():
        d = commands.decode_set_input_pos(commands.encode_set_input_pos(NODE, 0.0, v, -v))
        worst = max(worst, abs(d.velocity_ff_rev_s - v), abs(d.torque_ff_Nm + v))
    # 32.7675 and -32.7685 are ties in decimal but just inside in binary: they encode.
    must_encode = [FF_EDGE, -FF_EDGE, -32.768, 32.7674, -32.7684, 32.7675, -32.7685,
                   0.0005, -0.0005, 0.0015]
    must_raise = [32.7676, 32.768, -32.7686, -32.769, 1e6, math.nan, math.inf, -math.inf]
    edges = []
    for v in must_encode:
        for field in ("velocity", "torque"):
            kw = {"velocity_ff_rev_s": v} if field == "velocity" else {"torque_ff_Nm": v}
            try:
                d = commands.decode_set_input_pos(commands.encode_set_input_pos(NODE, 0.0, **kw))
                got = d.velocity_ff_rev_s if field == "velocity" else d.torque_ff_Nm
                ok = abs(got - v) <= 0.5 * lsb + 1e-12
                edges.append({"value": v, "field": field, "expect": "encode",
                              "got": got, "ok": ok})
            except ValueError as exc:
                edges.append({"value": v, "field": field, "expect": "encode",
                              "got": f"ValueError: {exc}", "ok": False})
    for v in must_raise:
        for field in ("velocity", "torque"):
            kw = {"velocity_ff_rev_s": v} if field == "velocity" else {"torque_ff_Nm": v}
            try:
                d = commands.decode_set_input_pos(commands.encode_set_input_pos(NODE, 0.0, **kw))
                got = d.velocity_ff_rev_s if field == "velocity" else d.torque_ff_Nm
                edges.append({"value": str(v), "field": field, "expect": "ValueError",
                              "got": got, "ok": False})
            except ValueError:
                edges.append({"value": str(v), "field": field, "expect": "ValueError",
                              "got": "ValueError", "ok": True})
    pos_edges = []
    for v in (3.4028234663852886e38, -3.4028234663852886e38, 3.5e38, math.nan):
        try:
            d = commands.decode_set_input_pos(commands.encode_set_input_pos(NODE, v))
            pos_edges.append({"value": str(v), "got": d.position_rev, "ok": v == d.position_rev})
        except ValueError:
            pos_edges.append({"value": str(v), "got": "ValueError",
                              "ok": not (math.isfinite(v) and abs(v) <= 3.4028234663852886e38)})
    return {"lsb": lsb, "max_error_in_range": worst, "max_error_in_lsb": worst / lsb,
            "edges": edges, "position_edges": pos_edges,
            "edge_failures": [e for e in edges + pos_edges if not e["ok"]]}



def _mit_round_trip(rg: Any, field: str, value: float) -> tuple[Any, float]:
    """Encode a command with ``field`` at ``value`` (the others mid-range), decode it,
    and return the encoding and the decoded value of ``field``."""
    args = {f: 0.5 * sum(rg.field_range(f)[:2]) for f in mit.COMMAND_FIELDS}
    args[field] = value
    enc = mit.encode_command(1, rg, args["position"], args["velocity"], args["kp"],
                             args["kd"], args["torque"])
    dec = mit.decode_command(enc.message, rg)
    got = {"position": dec.position_rad, "velocity": dec.velocity_rad_s,
           "kp": dec.kp_Nm_per_rad, "kd": dec.kd_Nm_s_per_rad,
           "torque": dec.torque_ff_Nm}[field]
    return enc, got

def mit_fields(rng: np.random.Generator, n: int) -> list[dict[str, Any]]:
    """Round trip of every MIT command field per model, edges and seeded values."""
    rows = []
    for name, rg in load_mit_models().items():
        for field in mit.COMMAND_FIELDS:
            lo, hi, bits = rg.field_range(field)
            step = rg.step(field)
            vals = [lo, hi, lo + step, hi - step, 0.5 * (lo + hi), *rng.uniform(lo, hi, n)]
            worst = 0.0
            for v in vals:
                enc, got = _mit_round_trip(rg, field, float(v))
                worst = max(worst, abs(got - v))
                assert not enc.clamped, (name, field, v, enc.clamped)
            beyond = []
            for v in (lo - step, hi + step, lo - 1e3 * step, hi + 1e3 * step):
                enc, got = _mit_round_trip(rg, field, float(v))
                edge = lo if v < lo else hi
                beyond.append({"value": v, "got": got, "flagged": field in enc.clamped,
                               "ok": field in enc.clamped and abs(got - edge) <= 1e-9 * max(
                                   1.0, abs(edge))})
            rows.append({"model": name, "field": field, "bits": bits, "lo": lo, "hi": hi,
                         "lsb": step, "max_error": worst, "max_error_in_lsb": worst / step,
                         "ok": worst <= 0.5 * step * (1 + 1e-9),
                         "beyond_range_ok": all(b["ok"] for b in beyond), "beyond": beyond})
    return rows


def _quantisers(mit_models: dict[str, mit.MitRanges]) -> dict[str, Any]:
    def odrive_q(offset: float) -> Any:
        def q(turns: float) -> tuple[float, bool]:
            v = turns + offset
            d = commands.decode_set_input_pos(commands.encode_set_input_pos(NODE, v))
            return d.position_rev - offset, False
        return q

    def mit_q(rg: mit.MitRanges) -> Any:
        def q(turns: float) -> tuple[float, bool]:
            enc = mit.encode_command(1, rg, turns * TWO_PI, 0.0, 0.0, 0.0, 0.0)
            return mit.decode_command(enc.message, rg).position_rad / TWO_PI, bool(enc.clamped)
        return q

    out: dict[str, Any] = {"odrive float32": odrive_q(0.0),
                           "odrive float32, 1000-turn offset": odrive_q(1000.0)}
    for name, rg in mit_models.items():
        out[f"MIT {name} 16-bit"] = mit_q(rg)
    return out


def palm_pose_effect(rng: np.random.Generator, n: int) -> dict[str, Any]:
    """Palm tilt / position error caused by position quantisation, per scheme."""
    model = WristModel.from_config()
    amap = ActuationMap.from_config(model.config)
    motors_cfg = load_motors_config()
    specs: list[MotorSpec] = [motors_cfg.motor(nm) for nm in amap.motor_names]
    limits = load_motor_limits()
    lim = model.config.limits
    lo = np.array([limits[nm][0] for nm in amap.motor_names])
    hi = np.array([limits[nm][1] for nm in amap.motor_names])
    quant = _quantisers(load_mit_models())
    res = {k: {"tilt_deg": [], "pos_mm": [], "clamped": 0, "joint_err": [0.0] * 3}
           for k in quant}
    states, tries = 0, 0
    while states < n and tries < 20 * n:
        tries += 1
        m = rng.uniform(lo, hi)
        try:
            eq = model.equilibrium(amap.rest_lengths_from_motors(m))
        except (EquilibriumError, ValueError):  # no equilibrium, or rest length <= 0
            continue
        t = eq.tendon_tensions
        if not (eq.stable and t.min() >= lim.tension_min_N and t.max() <= lim.tension_max_N
                and eq.tendon_lengths.min() >= lim.min_remaining_tendon_length_m):
            continue
        states += 1
        tilt0 = np.asarray(eq.palm_tilt_twist[0])
        for name, q in quant.items():
            mq = np.empty(3)
            clamped = False
            for i, spec in enumerate(specs):
                turns = float(spec.turns_from_joint(float(m[i])))
                tq, c = q(turns)
                clamped |= c
                mq[i] = spec.joint_from_turns(float(tq))
                res[name]["joint_err"][i] = max(res[name]["joint_err"][i], abs(mq[i] - m[i]))
            if clamped:
                res[name]["clamped"] += 1
                continue
            eq_q = model.equilibrium(amap.rest_lengths_from_motors(mq), start=eq)
            res[name]["tilt_deg"].append(math.degrees(float(np.linalg.norm(
                np.asarray(eq_q.palm_tilt_twist[0]) - tilt0))))
            res[name]["pos_mm"].append(1e3 * float(np.linalg.norm(
                eq_q.palm_position - eq.palm_position)))
    out = {}
    for name, r in res.items():
        out[name] = {
            "states": states,
            "clamped_states": r["clamped"],
            "tilt_error_max_deg": max(r["tilt_deg"], default=None),
            "tilt_error_rms_deg": (float(np.sqrt(np.mean(np.square(r["tilt_deg"]))))
                                   if r["tilt_deg"] else None),
            "position_error_max_mm": max(r["pos_mm"], default=None),
            "joint_error_max": dict(zip(amap.motor_names, r["joint_err"], strict=True)),
        }
    return {"states": states, "draws": tries, "schemes": out}


def run(seed: int, cases: int, pose_states: int) -> dict[str, Any]:
    """All three parts; the report."""
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    rep: dict[str, Any] = {
        "seed": seed,
        "odrive_position": odrive_position(rng, cases),
        "odrive_feedforward": odrive_feedforward(rng, cases),
        "mit_fields": mit_fields(rng, cases),
        "palm_pose": palm_pose_effect(rng, pose_states),
    }
    failures = [{"part": "odrive feed-forward edge", **e}
                for e in rep["odrive_feedforward"]["edge_failures"]]
    failures += [{"part": "mit field", "model": r["model"], "field": r["field"],
                  "max_error_in_lsb": r["max_error_in_lsb"]}
                 for r in rep["mit_fields"] if not (r["ok"] and r["beyond_range_ok"])]
    if rep["odrive_feedforward"]["max_error_in_lsb"] > 0.5 + 1e-9:
        failures.append({"part": "odrive feed-forward rounding",
                         "max_error_in_lsb": rep["odrive_feedforward"]["max_error_in_lsb"]})
    rep["failures"] = failures
    rep["wall_s"] = time.perf_counter() - t0
    return rep


def print_report(rep: dict[str, Any]) -> None:
    """Print the tables (Markdown)."""
    print("ODrive Input_Pos float32 round trip\n")
    print("| turns | max error turns | ULP | capstan rad (gear 1) | screw m (2 mm lead) |")
    print("|---|---|---|---|---|")
    for r in rep["odrive_position"]:
        a, b = r["decade_turns"]
        print(f"| {a:g}…{b:g} | {r['max_error_turns']:.2e} | {r['max_error_ulp']:.2f} | "
              f"{r['max_error_capstan_rad']:.2e} | {r['max_error_screw_m']:.2e} |")
    ff = rep["odrive_feedforward"]
    print(f"\nVel_FF / Torque_FF int16 × {ff['lsb']}: max in-range error "
          f"{ff['max_error_in_range']:.2e}"
          f" ({ff['max_error_in_lsb']:.3f} LSB); edge checks "
          f"{len(ff['edges']) - len([e for e in ff['edges'] if not e['ok']])}/{len(ff['edges'])}"
          f" as expected, position edges {sum(e['ok'] for e in ff['position_edges'])}/"
          f"{len(ff['position_edges'])}")
    for e in ff["edge_failures"]:
        print(f"  UNEXPECTED: {e}")
    print("\nMIT command fields\n")
    print("| model | field | bits | range | LSB | max error (LSB) | beyond range clamped+flagged |")
    print("|---|---|---|---|---|---|---|")
    for r in rep["mit_fields"]:
        print(f"| {r['model']} | {r['field']} | {r['bits']} | [{r['lo']:g}, {r['hi']:g}] | "
              f"{r['lsb']:.3g} | {r['max_error_in_lsb']:.3f} | "
              f"{'yes' if r['beyond_range_ok'] else 'NO'} |")
    pp = rep["palm_pose"]
    print(f"\nPalm pose from quantised motor positions ({pp['states']} feasible states)\n")
    print("| scheme | clamped states | tilt max ° | tilt rms ° | position max mm | "
          "joint max M1 rad / M2 rad / M3 m |")
    print("|---|---|---|---|---|---|")
    for name, s in pp["schemes"].items():
        je = s["joint_error_max"]
        tm = s["tilt_error_max_deg"]
        if tm is None:
            cells = "– | – | –"
        else:
            cells = (f"{tm:.2e} | {s['tilt_error_rms_deg']:.2e} | "
                     f"{s['position_error_max_mm']:.2e}")
        print(f"| {name} | {s['clamped_states']} | {cells} | "
              f"{je['M1']:.2e} / {je['M2']:.2e} / {je['M3']:.2e} |")
    print(f"\nfailures: {len(rep['failures'])}")
    for f in rep["failures"]:
        print(f"  {f}")


def main(argv: list[str] | None = None) -> int:
    """Command line entry point; exit status 1 when there are failures."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cases", type=int, default=2000, help="seeded values per field / decade")
    p.add_argument("--pose-states", type=int, default=300)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--out", type=Path, default=Path("bench-results/stress_codecs.json"))
    a = p.parse_args(argv)
    rep = run(a.seed, a.cases, a.pose_states)
    print_report(rep)
    print(f"\nwall {rep['wall_s']:.1f} s")
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(rep, indent=1, default=str))
    print(f"wrote {a.out}")
    return 1 if rep["failures"] else 0


if __name__ == "__main__":
    sys.exit(main())
