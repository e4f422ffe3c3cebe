#!/usr/bin/env python3
"""Benchmark the control loop: tick cost per scene and stage, real-time lateness,
bus load, and what skipping unneeded work saves.

Three parts, each measured in this run (the machine is noisy: medians and ratios):

1. every built-in scene on the simulated clock: tick compute p50/p99/max, the
   per-stage split, wall time and the factor faster than real time, beside the same
   scenes run by *today's* code (``--baseline REV``, default ``main``: that revision's
   ``src`` and ``config`` unpacked from git into a temporary folder and measured by
   this script in a subprocess, so both columns come from one run on one machine),
   and per scene one instrumented run (wrappers composed here) for the tick's CPU
   time, which a loaded machine's preemption does not inflate, and the in-process
   loopback's share of the send stage;
2. the same scenes with skipping off (Ruckig replans idle axes, the safety check
   solves the statics every tick, the virtual wrist re-solves at every step) side by
   side with skipping on;
3. real-time lateness of the loop against the virtual wrist (real clock) at the
   default rate and at 1 kHz: p50/p99/max, overruns, command success rate.

Usage: ``python tools/bench_loop.py [--baseline REV | --no-baseline] [--repeat N]
[--realtime-scene NAME] [--skip-realtime] [--out FILE]``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

from wristctl.control.predictor import StaticsPredictor
from wristctl.control.session import prepare, run_scene
from wristctl.scenes import builtin_scene_names

US = 1e6


def _run(name: str, prepared, **kwargs) -> tuple[dict, float]:
    t0 = time.perf_counter()
    summary = run_scene(name, prepared=prepared, handle_signals=False, **kwargs)
    return summary, time.perf_counter() - t0


# ----------------------------------------------------------- part 2's baseline
# Computing everything a run could compute, composed here from the public pieces so
# that no production function carries a switch for it.

class SolveEveryTick(StaticsPredictor):
    """The safety check's baseline: solve the statics exactly at every query and
    keep no linearisation point."""

    def _nearest_du(self, u):
        self._u = self._u[:0]
        for store in (self._urows, self._T, self._L, self._dT, self._dL, self._R, self._dphi,
                      self._r, self._q, self._dr, self._base, self._J, self._qt):
            store.clear()
        i = self._add(u)
        return i, u - self._u[i]

    def check_values(self, motors):
        self._check_key = None  # no answer kept from the last query either
        return super().check_values(motors)


def _run_everything(name: str, prepared) -> tuple[dict, float]:
    """``name`` with skipping off: Ruckig replans idle axes, the safety check solves
    the statics every tick, the virtual wrist re-solves its plant at every step."""
    from wristctl.control.session import open_scene  # not in the baseline's tree
    from wristctl.sim import load_sim_config

    sim = load_sim_config()
    sim = dataclasses.replace(sim, plant=dataclasses.replace(
        sim.plant, recompute_threshold_m=0.0, pose_threshold_m=0.0, min_solve_interval_s=0.0))
    p = dataclasses.replace(prepared, predictor=SolveEveryTick(
        prepared.model, prepared.actuation, prepared.settings.tension_model_radius_m))
    t0 = time.perf_counter()
    with open_scene(name, prepared=p, sim=sim) as run:
        run.controller._planned_axes = lambda task: None  # every axis, every move
        summary = run.run(handle_signals=False)
    return summary, time.perf_counter() - t0


STAGES = ("feedback", "safety", "trajectory", "ik", "limits", "send", "record")


def _instrumented(name: str, prepared) -> dict:
    """One more run of ``name`` with the tick and the loopback's send wrapped here (not
    in production code): per tick, the CPU time of the thread (``time.thread_time``:
    what the tick computed, without the time the OS gave other processes) and the
    wall time the in-process loopback spent delivering the tick's frames (part of the
    send stage; the loopback belongs to the simulator).  Returns medians/p99 [s]."""
    import numpy as np

    from wristctl.control.controller import Controller
    from wristctl.sim.loopback import LoopbackBus

    cpu: list[float] = []
    loop = [0.0]
    per_tick: list[float] = []
    tick, send = Controller._tick, LoopbackBus.send

    def timed_tick(self, *args, **kwargs):
        loop[0] = 0.0
        c0 = time.thread_time()
        done = tick(self, *args, **kwargs)
        cpu.append(time.thread_time() - c0)
        per_tick.append(loop[0])
        return done

    def timed_send(self, msg, timeout=None):
        t0 = time.perf_counter()
        try:
            return send(self, msg, timeout)
        finally:
            loop[0] += time.perf_counter() - t0

    Controller._tick, LoopbackBus.send = timed_tick, timed_send
    try:
        _run(name, prepared)
    finally:
        Controller._tick, LoopbackBus.send = tick, send
    c = np.array(cpu)
    return {"cpu_p50_s": float(np.percentile(c, 50)), "cpu_p99_s": float(np.percentile(c, 99)),
            "loopback_p50_s": float(np.median(per_tick))}


def measure_scenes(repeat: int) -> list[dict]:
    """Part 1 with the ``wristctl`` this interpreter imports: per scene, the medians
    over ``repeat`` runs of tick compute p50/p99/max and stage p50s [s]."""
    rows = []
    for name in builtin_scene_names():
        t0 = time.perf_counter()
        p = prepare(name, table_progress=False)
        prepare_s = time.perf_counter() - t0
        runs = [_run(name, p) for _ in range(repeat)]
        inst = _instrumented(name, p)
        med = statistics.median
        s = runs[-1][0]
        rows.append({
            "scene": name, "space": s["space"], "sim_s": s["duration_s"],
            "wall_s": med(w for _, w in runs),
            "realtime_factor": s["duration_s"] / med(w for _, w in runs),
            "tick_compute_s": {k: med(r["tick_compute_s"][k] for r, _ in runs)
                               for k in ("p50", "p99", "max")},
            "stages_p50_s": {k: med(r["tick_stage_s"][k]["p50"] for r, _ in runs)
                             for k in STAGES if k in s["tick_stage_s"]},
            "bus_load": s["bus_load"], "faults": s["faults"], "prepare_s": prepare_s,
            "instrumented": inst,
        })
    return rows


def baseline_scenes(rev: str, repeat: int) -> tuple[str, list[dict]]:
    """Part 1 measured on revision ``rev`` of this repository (its ``src`` and
    ``config`` from ``git archive``), in a subprocess; returns (commit, rows)."""
    repo = Path(__file__).resolve().parent.parent
    commit = subprocess.run(["git", "rev-parse", "--short", rev], cwd=repo, check=True,
                            capture_output=True, text=True).stdout.strip()
    with tempfile.TemporaryDirectory(prefix="bench-loop-baseline-") as tmp:
        archive = Path(tmp) / "tree.tar"
        subprocess.run(["git", "archive", "-o", str(archive), commit, "src", "config"],
                       cwd=repo, check=True)
        with tarfile.open(archive) as tar:
            tar.extractall(tmp)  # our own repository's files
        out = Path(tmp) / "scenes.json"
        env = {k: v for k, v in os.environ.items() if k != "WRISTCTL_CONFIG_DIR"}
        env["PYTHONPATH"] = str(Path(tmp) / "src")
        subprocess.run([sys.executable, __file__, "--scenes-only", str(out),
                        "--repeat", str(repeat)], cwd=tmp, env=env, check=True)
        return commit, json.loads(out.read_text())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--realtime-scene", default="diagonal",
                    help="scene for the real-time lateness runs (default diagonal)")
    ap.add_argument("--skip-realtime", action="store_true", help="leave out part 3")
    ap.add_argument("--out", default="bench-results/loop.json", help="JSON output file")
    ap.add_argument("--baseline", default="main", metavar="REV",
                    help="git revision whose code is 'today' in part 1 (default main)")
    ap.add_argument("--no-baseline", action="store_true", help="leave out today's column")
    ap.add_argument("--repeat", type=int, default=3,
                    help="runs per scene in part 1; medians are reported (default 3)")
    ap.add_argument("--scenes-only", metavar="JSON", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.scenes_only:  # the baseline's subprocess: part 1 only, as JSON
        Path(args.scenes_only).write_text(json.dumps(measure_scenes(args.repeat)))
        return 0

    base_commit, base = None, {}
    if not args.no_baseline:
        print(f"1. measuring today's path ({args.baseline}) in a subprocess ...", flush=True)
        base_commit, rows = baseline_scenes(args.baseline, args.repeat)
        base = {r["scene"]: r for r in rows}
    scenes = measure_scenes(args.repeat)
    prepared = {name: prepare(name, table_progress=False)
                for name in {"stiffen", "cone", "square", "wave", args.realtime_scene}}

    print(f"1. scenes on the simulated clock, medians of {args.repeat} runs; tick compute "
          f"today ({base_commit or '-'}) vs new")
    print(f"{'scene':12s} {'space':5s} {'sim s':>6s} {'wall s':>6s} {'x real':>6s} "
          f"{'p50 today':>9s} {'p50 new':>7s} {'p99 today':>9s} {'p99 new':>7s} "
          f"{'max new':>7s}  stage p50 us new (feedback/safety/trajectory/ik/limits/send/"
          "record)  bus load")
    cpu_rows = []
    for row in scenes:
        b = base.get(row["scene"])
        tc, st = row["tick_compute_s"], row["stages_p50_s"]
        if b is not None:
            row["today"] = {"commit": base_commit, "tick_compute_s": b["tick_compute_s"],
                            "stages_p50_s": b["stages_p50_s"], "wall_s": b["wall_s"],
                            "instrumented": b.get("instrumented")}
        split = "/".join(f"{st[k] * US:.0f}" if k in st else "-" for k in STAGES)
        today = (f"{b['tick_compute_s']['p50'] * US:9.0f}" if b else f"{'-':>9s}",
                 f"{b['tick_compute_s']['p99'] * US:9.0f}" if b else f"{'-':>9s}")
        print(f"{row['scene']:12s} {row['space']:5s} {row['sim_s']:6.2f} {row['wall_s']:6.2f} "
              f"{row['realtime_factor']:6.1f} {today[0]} {tc['p50'] * US:7.0f} {today[1]} "
              f"{tc['p99'] * US:7.0f} {tc['max'] * US:7.0f}  {split:<44s} "
              f"{row['bus_load'] * 100:5.1f} %")
        bi = b.get("instrumented") if b is not None else None
        ni = row["instrumented"]
        cpu_rows.append(
            f"{row['scene']:12s} "
            + (f"{bi['cpu_p50_s'] * US:9.0f} {ni['cpu_p50_s'] * US:7.0f} "
               f"{bi['cpu_p99_s'] * US:9.0f} {ni['cpu_p99_s'] * US:7.0f} "
               f"{bi['loopback_p50_s'] * US:13.1f} " if bi else
               f"{'-':>9s} {ni['cpu_p50_s'] * US:7.0f} {'-':>9s} {ni['cpu_p99_s'] * US:7.0f} "
               f"{'-':>13s} ")
            + f"{ni['loopback_p50_s'] * US:11.1f} {row['stages_p50_s']['send'] * US:8.0f}")
    print("\n1b. the same scenes, one instrumented run each: tick CPU time (thread_time, "
          "without preemption) and the in-process loopback's share of the send stage")
    print(f"{'scene':12s} {'cpu p50 t':>9s} {'new':>7s} {'cpu p99 t':>9s} {'new':>7s} "
          f"{'loopback t us':>13s} {'new us':>11s} {'send new':>8s}")
    print("\n".join(cpu_rows))

    print("\n2. skipping what a scene does not need: off vs on")
    print(f"{'scene':12s} {'wall off':>8s} {'wall on':>8s} {'ratio':>6s} {'p50 off':>8s} "
          f"{'p50 on':>7s} {'ratio':>6s} {'solves off':>10s} {'solves on':>9s}")
    skipping = []
    for name in ("stiffen", "cone", "square", "wave"):
        on, w_on = _run(name, prepared[name])
        off, w_off = _run_everything(name, prepared[name])
        solves_on = on["virtual_wrist"]["plant_solves"] + on["statics_solves_in_loop"]
        solves_off = off["virtual_wrist"]["plant_solves"] + off["statics_solves_in_loop"]
        row = {"scene": name, "wall_off_s": w_off, "wall_on_s": w_on,
               "tick_p50_off_s": off["tick_compute_s"]["p50"],
               "tick_p50_on_s": on["tick_compute_s"]["p50"],
               "tick_p99_off_s": off["tick_compute_s"]["p99"],
               "tick_p99_on_s": on["tick_compute_s"]["p99"],
               "statics_solves_off": solves_off, "statics_solves_on": solves_on}
        skipping.append(row)
        print(f"{name:12s} {w_off:8.2f} {w_on:8.2f} {w_off / w_on:6.1f} "
              f"{row['tick_p50_off_s'] * US:8.0f} {row['tick_p50_on_s'] * US:7.0f} "
              f"{row['tick_p50_off_s'] / row['tick_p50_on_s']:6.1f} {solves_off:10d} "
              f"{solves_on:9d}")

    realtime = []
    if not args.skip_realtime:
        print(f"\n3. real-time lateness ({args.realtime_scene}, real clock, virtual wrist "
              "in a thread)")
        print(f"{'rate Hz':>7s} {'late p50':>9s} {'p99':>7s} {'max':>7s} {'compute p99':>11s} "
              f"{'overruns':>8s} {'success':>8s} {'bus load':>8s}")
        for rate in (prepared[args.realtime_scene].settings.rate_hz, 1000.0):
            s, _ = _run(args.realtime_scene, prepared[args.realtime_scene], realtime=True,
                        rate_hz=rate)
            la = s["lateness_s"]
            row = {"rate_hz": rate, "lateness_s": la, "tick_compute_s": s["tick_compute_s"],
                   "overruns": s["overruns"], "ticks": s["ticks"],
                   "command_success_rate": s["command_success_rate"],
                   "bus_load": s["bus_load"], "faults": s["faults"]}
            realtime.append(row)
            print(f"{rate:7.0f} {la['p50'] * US:9.0f} {la['p99'] * US:7.0f} {la['max'] * US:7.0f} "
                  f"{s['tick_compute_s']['p99'] * US:11.0f} {s['overruns']:8d} "
                  f"{s['command_success_rate'] * 100:7.2f}% {s['bus_load'] * 100:7.1f}%")

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({
        "machine": {"python": sys.version.split()[0], "platform": platform.platform()},
        "scenes": scenes, "skipping": skipping, "realtime": realtime,
        "baseline": base_commit,
        "targets": {"tick_p50_s": 50e-6, "tick_p99_s": 150e-6,
                    "tick_p99_motor_space_s": 200e-6, "tick_p99_task_space_s": 300e-6,
                    "lateness_p99_s": 200e-6, "square_realtime_factor": 10.0},
    }, indent=2))
    print(f"\nwrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
