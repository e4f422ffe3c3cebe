#!/usr/bin/env python3
"""Benchmark the control loop: tick cost per scene and stage, real-time lateness,
bus load, and what skipping unneeded work saves.

Three parts, each measured in this run (the machine is noisy: medians and ratios):

1. the scenes (``--scenes``, default every built-in one) on the simulated clock: tick
   compute p50/p99/max and the per-stage split (the controller's own summary), wall
   time and the factor faster than real time, beside the same scenes measured by this
   script on revision ``--baseline REV`` (default ``main``), checked out into a
   temporary ``git worktree`` (``tools/_baseline.py``) and run in a subprocess on its
   ``src/``, alternating scene by scene, so both columns come from one run on one
   machine (an interpreter per baseline scene: its start is not timed); and per scene one more
   run for the tick's CPU time (``time.thread_time``, which a loaded machine's
   preemption does not inflate: ``tools/tick_trace.py``'s trace, which wraps the
   controller's tick; a tree where that trace's private names are missing gets "-")
   and one under ``cProfile`` for the in-process loopback's share of the send stage
   (the time of ``LoopbackBus.send`` called from outside the simulator, per tick: a
   mean, not a median);
2. the same scenes with skipping off (``--skipping-scenes``; Ruckig replans idle
   axes, the safety check solves the statics every tick, the virtual wrist re-solves
   at every step) side by side with skipping on, all composed here from public
   pieces: the exact-solve predictor, the plant's thresholds at 0, and the scene
   declaring every axis among its ``moves`` (Ruckig plans the axes a scene moves);
3. real-time lateness of the loop against the virtual wrist (real clock) at the
   default rate and at 1 kHz: p50/p99/max, overruns, command success rate.

Usage: ``python tools/bench_loop.py [--baseline REV | --no-baseline] [--repeat N]
[--scenes NAME ...] [--skipping-scenes NAME ...] [--realtime-scene NAME]
[--skip-realtime] [--out FILE]``
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import dataclasses
import json
import platform
import pstats
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _baseline import checkout, short_commit, tree_env
from wristctl.scenes import MOTOR_AXES, builtin_scene_names

try:
    from wristctl.session import open_scene, prepare, run_scene
except ImportError:  # a baseline commit from before the session layer left control/
    from wristctl.control.session import open_scene, prepare, run_scene

US = 1e6
#: The scenes of part 2 (default): one per kind of work a scene can skip.
SKIPPING_SCENES = ("stiffen", "cone", "square", "wave")


def _run(name: str, prepared, **kwargs) -> tuple[dict, float]:
    t0 = time.perf_counter()
    summary = run_scene(name, prepared=prepared, handle_signals=False, **kwargs)
    return summary, time.perf_counter() - t0


# ----------------------------------------------------------- part 2's baseline
# Computing everything a run could compute, composed here from the public pieces so
# that no production function carries a switch for it.

class SolveEveryTick:
    """The safety check's baseline: the controller's predictor queries answered by an
    exact statics solve each (warm-started from the last), no linearisation point kept.

    Parameters
    ----------
    model : WristModel
    actuation : ActuationMap
    gravity : ndarray, shape (3,), optional
        The scene's gravity [m/s²] (the prepared predictor's).
    """

    def __init__(self, model, actuation, gravity=None) -> None:
        self.model, self.actuation, self.gravity = model, actuation, gravity
        self.solves = 0
        self._last = None

    def evaluate(self, motors):
        """Tensions [N], lengths [m], palm position [m] and quaternion, solved."""
        res = self.model.equilibrium(self.actuation.rest_lengths_from_motors(motors),
                                     gravity=self.gravity, start=self._last)
        self._last = res
        self.solves += 1
        return (res.tendon_tensions.copy(), res.tendon_lengths.copy(), res.position("palm"),
                res.quaternion("palm"))

    def check_limits(self, motors):
        """:meth:`StaticsPredictor.check_limits`'s answer, from an exact solve."""
        prediction = self.evaluate(motors)
        t, length = prediction[0], prediction[1]
        return float(t.min()), float(t.max()), float(length.min()), prediction

    def palm_of(self, prediction):
        """:meth:`StaticsPredictor.palm_of` for :meth:`check_limits`' prediction."""
        return tuple(prediction[2].tolist()), tuple(prediction[3].tolist())

    def check_values(self, motors):
        """:meth:`StaticsPredictor.check_values`'s answer, from an exact solve."""
        t_min, t_max, l_min, prediction = self.check_limits(motors)
        return (t_min, t_max, l_min, *self.palm_of(prediction))


def _run_everything(name: str, prepared) -> tuple[dict, float]:
    """``name`` with skipping off: Ruckig replans idle axes, the safety check solves
    the statics every tick, the virtual wrist re-solves its plant at every step.
    Returns the summary and the wall time."""
    from wristctl.sim import load_sim_config

    sim = load_sim_config()
    sim = dataclasses.replace(sim, plant=dataclasses.replace(
        sim.plant, recompute_threshold_m=0.0, pose_threshold_m=0.0, min_solve_interval_s=0.0))
    # Every axis declared moving: Ruckig plans all three in every move.
    p = dataclasses.replace(
        prepared, scene=dataclasses.replace(prepared.scene, moves=MOTOR_AXES),
        predictor=SolveEveryTick(prepared.model, prepared.actuation,
                                 prepared.predictor.gravity))
    t0 = time.perf_counter()
    with open_scene(name, prepared=p, sim=sim) as run:
        summary = run.run(handle_signals=False)
    return summary, time.perf_counter() - t0


STAGES = ("feedback", "safety", "trajectory", "ik", "limits", "send", "record")


def _tick_cpu(name: str, prepared) -> dict:
    """One more run of ``name`` traced by ``tools/tick_trace.py`` (wrappers on the
    controller's private tick, composed there): per-tick CPU time p50/p99 [s], or
    ``{"skipped": why}`` where this tree lacks the names the trace wraps."""
    import numpy as np

    import tick_trace

    try:
        cpu = tick_trace.trace(name, prepared)["cpu"]
    except AttributeError as e:
        return {"skipped": f"tick_trace on this tree: {e}"}
    return {"cpu_p50_s": float(np.percentile(cpu, 50)),
            "cpu_p99_s": float(np.percentile(cpu, 99))}


def _loopback_per_tick(name: str, prepared) -> dict:
    """One run of ``name`` under cProfile: the time the controller's sends spend in
    the in-process loopback (``LoopbackBus.send`` called from outside
    ``wristctl/sim/``), per tick [s] (a mean)."""
    prof = cProfile.Profile()
    with open_scene(name, prepared=prepared) as run:
        prof.enable()
        try:
            summary = run.run(handle_signals=False)
        finally:
            prof.disable()
    total = 0.0
    found = False
    for (file, _, func), (*_, callers) in pstats.Stats(prof).stats.items():  # type: ignore[attr-defined]
        if func == "send" and file.replace("\\", "/").endswith("wristctl/sim/loopback.py"):
            found = True
            total += sum(edge[3] for caller, edge in callers.items()
                         if "wristctl/sim/" not in caller[0].replace("\\", "/"))
    if not found:
        return {"skipped": "no LoopbackBus.send in the profile"}
    return {"loopback_mean_s": total / summary["ticks"]}


def measure_scenes(names: list[str], repeat: int) -> list[dict]:
    """Part 1 with the ``wristctl`` this interpreter imports: per scene, the medians
    over ``repeat`` runs of tick compute p50/p99/max and stage p50s [s]."""
    rows = []
    for name in names:
        t0 = time.perf_counter()
        p = prepare(name, table_progress=False)
        prepare_s = time.perf_counter() - t0
        runs = [_run(name, p) for _ in range(repeat)]
        inst = {**_tick_cpu(name, p), **_loopback_per_tick(name, p)}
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


def baseline_scene(tree: Path, name: str, repeat: int) -> dict:
    """Part 1 of scene ``name`` measured by this script on another tree (a worktree),
    in a subprocess on its ``src/``; its row."""
    with tempfile.TemporaryDirectory(prefix="bench-loop-") as tmp:
        out = Path(tmp) / "scenes.json"
        subprocess.run([sys.executable, str(Path(__file__).resolve()), "--scenes-only",
                        str(out), "--repeat", str(repeat), "--scenes", name],
                       cwd=tree, env=tree_env(tree), check=True)
        (row,) = json.loads(out.read_text())
        return row


def measure_part1(names: list[str], repeat: int, rev: str | None) -> tuple[list[dict], dict]:
    """Part 1 on this tree and, with ``rev``, on that commit (checked out in a
    temporary worktree), alternating scene by scene; (rows, baseline rows by scene)."""
    rows, base = [], {}
    with contextlib.ExitStack() as stack:
        tree = stack.enter_context(checkout(rev)) if rev else None
        for name in names:
            if tree is not None:
                base[name] = baseline_scene(tree, name, repeat)
            rows.extend(measure_scenes([name], repeat))
    return rows, base


def _label(scene: str) -> str:
    """A scene's name for the tables (a scene file's stem)."""
    return Path(scene).stem[:12]


def _us(x: float | None, width: int, digits: int = 0) -> str:
    return f"{'-':>{width}s}" if x is None else f"{x * US:{width}.{digits}f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", metavar="NAME", default=None,
                    help="scenes of part 1, built-in names or scene files (default: every "
                         "built-in scene)")
    ap.add_argument("--skipping-scenes", nargs="*", metavar="NAME", default=None,
                    help="scenes of part 2 (default: " + " ".join(SKIPPING_SCENES) + "; "
                         "none to leave part 2 out)")
    ap.add_argument("--realtime-scene", default="diagonal",
                    help="scene for the real-time lateness runs (default diagonal)")
    ap.add_argument("--skip-realtime", action="store_true", help="leave out part 3")
    ap.add_argument("--out", default="bench-results/loop.json", help="JSON output file")
    ap.add_argument("--baseline", default="main", metavar="REV",
                    help="commit measured beside this tree in part 1, checked out in a "
                         "temporary git worktree (default main)")
    ap.add_argument("--no-baseline", action="store_true", help="leave out the baseline column")
    ap.add_argument("--repeat", type=int, default=3,
                    help="runs per scene in part 1; medians are reported (default 3)")
    ap.add_argument("--scenes-only", metavar="JSON", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error(f"--repeat must be at least 1, got {args.repeat}")
    # A scene file by its absolute path: the baseline's subprocess runs in its worktree.
    names = [str(Path(n).resolve()) if Path(n).is_file() else n
             for n in args.scenes or builtin_scene_names()]
    skipping = SKIPPING_SCENES if args.skipping_scenes is None else args.skipping_scenes
    if args.scenes_only:  # the baseline's subprocess: part 1 only, as JSON
        Path(args.scenes_only).write_text(json.dumps(measure_scenes(names, args.repeat)))
        return 0
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)

    base_commit, base, label = None, {}, "base"
    if not args.no_baseline:
        try:
            base_commit = short_commit(args.baseline)
        except ValueError as e:
            ap.error(str(e))
        label = args.baseline[:8]
        print(f"1. measuring {args.baseline} ({base_commit}) in a git worktree, alternating "
              "with this tree scene by scene ...", flush=True)
    scenes, base = measure_part1(names, args.repeat, None if args.no_baseline else args.baseline)

    print(f"\n1. scenes on the simulated clock, medians of {args.repeat} runs; tick compute "
          f"[us], {label} = {base_commit or '-'}, tree = this tree")
    print(f"{'scene':12s} {'space':5s} {'sim s':>6s} {'wall s':>6s} {'x real':>6s} "
          f"{'p50 ' + label:>13s} {'p50 tree':>8s} {'p99 ' + label:>13s} {'p99 tree':>8s} "
          f"{'max tree':>8s}  stage p50 us tree (feedback/safety/trajectory/ik/limits/send/"
          "record)  bus load")
    cpu_rows = []
    for row in scenes:
        b = base.get(row["scene"])
        tc, st = row["tick_compute_s"], row["stages_p50_s"]
        if b is not None:
            row["baseline"] = {"commit": base_commit, "tick_compute_s": b["tick_compute_s"],
                               "stages_p50_s": b["stages_p50_s"], "wall_s": b["wall_s"],
                               "instrumented": b.get("instrumented")}
        split = "/".join(f"{st[k] * US:.0f}" if k in st else "-" for k in STAGES)
        bt = b["tick_compute_s"] if b else {}
        print(f"{_label(row['scene']):12s} {row['space']:5s} {row['sim_s']:6.2f} "
              f"{row['wall_s']:6.2f} {row['realtime_factor']:6.1f} {_us(bt.get('p50'), 13)} "
              f"{tc['p50'] * US:8.0f} {_us(bt.get('p99'), 13)} {tc['p99'] * US:8.0f} "
              f"{tc['max'] * US:8.0f}  {split:<44s} {row['bus_load'] * 100:5.1f} %")
        bi = (b.get("instrumented") or {}) if b else {}
        ni = row["instrumented"]
        cpu_rows.append(
            f"{_label(row['scene']):12s} {_us(bi.get('cpu_p50_s'), 13)} "
            f"{_us(ni.get('cpu_p50_s'), 8)} {_us(bi.get('cpu_p99_s'), 13)} "
            f"{_us(ni.get('cpu_p99_s'), 8)} {_us(bi.get('loopback_mean_s'), 13, 1)} "
            f"{_us(ni.get('loopback_mean_s'), 8, 1)} {st['send'] * US:9.0f}")
    print("\n1b. tick CPU time (thread_time, without preemption) and the in-process "
          "loopback's time per tick (a mean; part of the send stage) [us]")
    print(f"{'scene':12s} {'cpu p50 ' + label:>13s} {'tree':>8s} {'cpu p99 ' + label:>13s} "
          f"{'tree':>8s} {'loopback ' + label:>13s} {'tree':>8s} {'send tree':>9s}")
    print("\n".join(cpu_rows))
    for why in sorted({v for r in scenes + list(base.values())
                       for k, v in r["instrumented"].items() if k == "skipped"}):
        print(f"   skipped: {why}")

    skip_rows = []
    if skipping:
        print("\n2. skipping what a scene does not need: off vs on")
        print(f"{'scene':12s} {'wall off':>8s} {'wall on':>8s} {'ratio':>6s} {'p50 off':>8s} "
              f"{'p50 on':>7s} {'ratio':>6s} {'solves off':>10s} {'solves on':>9s}")
    for name in skipping:
        p = prepare(name, table_progress=False)
        on, w_on = _run(name, p)
        off, w_off = _run_everything(name, p)
        solves_on = on["virtual_wrist"]["plant_solves"] + on["statics_solves_in_loop"]
        solves_off = off["virtual_wrist"]["plant_solves"] + off["statics_solves_in_loop"]
        row = {"scene": name, "wall_off_s": w_off, "wall_on_s": w_on,
               "tick_p50_off_s": off["tick_compute_s"]["p50"],
               "tick_p50_on_s": on["tick_compute_s"]["p50"],
               "tick_p99_off_s": off["tick_compute_s"]["p99"],
               "tick_p99_on_s": on["tick_compute_s"]["p99"],
               "statics_solves_off": solves_off, "statics_solves_on": solves_on}
        skip_rows.append(row)
        print(f"{_label(name):12s} {w_off:8.2f} {w_on:8.2f} {w_off / w_on:6.1f} "
              f"{row['tick_p50_off_s'] * US:8.0f} {row['tick_p50_on_s'] * US:7.0f} "
              f"{row['tick_p50_off_s'] / row['tick_p50_on_s']:6.1f} {solves_off:10d} "
              f"{solves_on:9d}")

    realtime = []
    if not args.skip_realtime:
        rt = prepare(args.realtime_scene, table_progress=False)
        print(f"\n3. real-time lateness ({args.realtime_scene}, real clock, virtual wrist "
              "in a thread)")
        print(f"{'rate Hz':>7s} {'late p50':>9s} {'p99':>7s} {'max':>7s} {'compute p99':>11s} "
              f"{'overruns':>8s} {'success':>8s} {'bus load':>8s}")
        for rate in (rt.settings.rate_hz, 1000.0):
            s, _ = _run(args.realtime_scene, rt, realtime=True, rate_hz=rate)
            la = s["lateness_s"]
            row = {"rate_hz": rate, "lateness_s": la, "tick_compute_s": s["tick_compute_s"],
                   "overruns": s["overruns"], "ticks": s["ticks"],
                   "command_success_rate": s["command_success_rate"],
                   "bus_load": s["bus_load"], "faults": s["faults"]}
            realtime.append(row)
            print(f"{rate:7.0f} {la['p50'] * US:9.0f} {la['p99'] * US:7.0f} {la['max'] * US:7.0f} "
                  f"{s['tick_compute_s']['p99'] * US:11.0f} {s['overruns']:8d} "
                  f"{s['command_success_rate'] * 100:7.2f}% {s['bus_load'] * 100:7.1f}%")

    out.write_text(json.dumps({
        "machine": {"python": sys.version.split()[0], "platform": platform.platform()},
        "scenes": scenes, "skipping": skip_rows, "realtime": realtime,
        "baseline": args.baseline if base_commit else None, "baseline_commit": base_commit,
        "targets": {"tick_p50_s": 50e-6, "tick_p99_s": 150e-6,
                    "tick_p99_motor_space_s": 200e-6, "tick_p99_task_space_s": 300e-6,
                    "lateness_p99_s": 200e-6, "square_realtime_factor": 10.0},
    }, indent=2))
    print(f"\nwrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
