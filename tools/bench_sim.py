#!/usr/bin/env python3
"""Benchmark the virtual wrist on the simulated clock, this tree beside a baseline commit.

Every measurement runs in a worker subprocess per tree (this script with
``--worker``, ``PYTHONPATH=<tree>/src``), so this tree and the baseline are measured
by the same code; the parent sends the workers one case at a time, alternating
between the trees (the machine is noisy: both columns come from one run, medians and
ratios).  ``--baseline REV`` (default none: this tree alone) checks REV out into a
temporary ``git worktree`` beside the tree (``tools/_baseline.py``), removed at the end.
A baseline tree that lacks a public name a case uses gets "-" for that case, with
the error in the JSON.

1. ``run_scene`` of a built-in scene (``--scene``, default square) on the built-in
   virtual wrist, as ``wristctl run`` does: wall and CPU time and the factor faster
   than real time, end to end; then one run under ``cProfile`` per tree that splits
   the CPU time into the simulator's parts (drive models, bus, plant, motion
   capture, the wrist's own scheduling) and the controller.  Each function's own
   time goes to the part of the module it is defined in (``wristctl.sim.*`` by file,
   ``wristctl.control.*`` and the CAN driver to the controller); the time of shared
   code (numpy, python-can, the statics, the codecs) goes to its callers' parts, in
   proportion.  The profile's shares are scaled to the median CPU time of the plain
   runs; cProfile's per-call cost weighs most on the parts made of many small calls,
   so read the split as proportions, not as absolute costs;
2. a scripted host (Set_Input_Pos to the three drives at ``--rate`` Hz, M1/M2
   ±0.5 rad at 0.25 Hz, M3 ramping 3 mm in the first second) for ``--seconds`` of
   simulated time, every feedback frame read (the host costs little: this is nearly
   the simulator alone), on the in-process loopback ``wristctl run`` uses, on
   python-can's ``virtual`` interface and on the timing-model :class:`SimMedium` at
   1 Mbit/s: simulated seconds per wall second, CPU µs per simulated ms, equilibrium
   solves, frames and, for the medium, bus load and queueing delay;
3. the command a user types, end to end: ``python -m wristctl run <scene> --json`` in a
   fresh interpreter per run (start-up, the kernel's load from numba's cache, the
   preparation and the loop), ``--e2e-runs`` runs per tree interleaved after one
   warm-up run each (the kernel's and wristctl's caches filled): wall and CPU time
   (user + system of the process) and the factor faster than real time;
4. in this process, one sub-step of the drives' cascade for three axes as scalar
   Python, 3-element numpy arrays and a numba kernel (independent of the tree).

Prints tables and writes JSON.

Usage: ``python tools/bench_sim.py [--scene square] [--repeat 3] [--seconds 20]
[--rate 500] [--e2e-runs 5] [--baseline REV] [--out FILE]``
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import platform
import statistics
import subprocess
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _baseline import ROOT, checkout, short_commit, tree_env

#: Parts of the split, in print order; "other" is time no wristctl caller claims.
PARTS = ("drives", "bus", "plant", "mocap", "wrist", "controller", "other")
SIM_PARTS = ("drives", "bus", "plant", "mocap", "wrist")
#: Module files (below ``wristctl/``) whose functions' own time is a part's.
OWNERS = {"sim/odrive_axis.py": "drives", "sim/mit_motor.py": "drives",
          "sim/loopback.py": "bus", "sim/medium.py": "bus", "sim/plant.py": "plant",
          "sim/pose.py": "mocap", "sim/sensors.py": "mocap"}
#: The scripted host's buses.
BUSES = ("loopback", "virtual", "medium")
#: The errors a case of an older tree can raise for a public name it lacks.
MISSING = (ImportError, AttributeError, TypeError)


# ---------------------------------------------------------- measurements (in the worker)
def _owner(filename: str) -> str | None:
    """The part whose own time a function defined in ``filename`` is, or None (shared
    code: its time goes to its callers)."""
    path = filename.replace("\\", "/")
    if "/wristctl/" not in path:
        return None
    rel = path.rsplit("/wristctl/", 1)[1]
    if rel in OWNERS:
        return OWNERS[rel]
    if rel.startswith("sim/odrive/"):
        return "drives"  # the virtual ODrive (sim/odrive_axis.py in older trees)
    if rel.startswith("sim/"):
        return "wrist"  # the wrist's scheduling, faults, presets
    if rel.startswith(("control/", "cli/")) or rel in (
            "canbus/driver.py", "canbus/stream.py", "canbus/lifecycle.py", "trajectory.py"):
        return "controller"
    return None


def split_profile(stats: dict) -> dict[str, float]:
    """Own time of a ``pstats.Stats.stats`` table per part [s] (see the module text)."""
    memo: dict[Any, dict[str, float]] = {}

    def shares(func: Any, seen: frozenset) -> dict[str, float]:
        if func in memo:
            return memo[func]
        owner = _owner(func[0])
        if owner is not None:
            return {owner: 1.0}
        callers = stats[func][4] if func in stats else {}
        weights = {c: e[2] for c, e in callers.items() if c not in seen}
        total = sum(weights.values())
        if total <= 0.0:  # no time recorded on the edges: split by call counts
            weights = {c: float(e[1]) for c, e in callers.items() if c not in seen}
            total = sum(weights.values())
        out: dict[str, float] = {}
        if total <= 0.0:
            out = {"other": 1.0}
        else:
            for c, w in weights.items():
                for part, f in shares(c, seen | {func}).items():
                    out[part] = out.get(part, 0.0) + f * w / total
        if not seen:
            memo[func] = out
        return out

    parts = dict.fromkeys(PARTS, 0.0)
    for func, (_, _, tt, _, _) in stats.items():
        if tt > 0.0:
            for part, f in shares(func, frozenset()).items():
                parts[part] += tt * f
    return parts


class Scene:
    """One scene prepared once in the worker, run as ``wristctl run`` runs it."""

    def __init__(self, scene: str, rate_hz: float | None) -> None:
        try:
            from wristctl.session import prepare
        except ImportError:  # a baseline from before the session layer left control/
            from wristctl.control.session import prepare

        self.scene, self.rate_hz = scene, rate_hz
        self.prepared = prepare(scene, table_progress=False)
        self.run()  # warm: imports, kernel cache, first-run allocations

    def run(self, profile: bool = False) -> dict[str, Any]:
        """One run; with ``profile`` under cProfile, its split per part."""
        import cProfile
        import pstats

        try:
            from wristctl.session import open_scene
        except ImportError:  # a baseline from before the session layer left control/
            from wristctl.control.session import open_scene

        prof = cProfile.Profile() if profile else None
        t0, c0 = time.perf_counter(), time.process_time()
        with open_scene(self.scene, prepared=self.prepared, rate_hz=self.rate_hz) as run:
            if prof is not None:
                prof.enable()
            try:
                s = run.run(handle_signals=False)
            finally:
                if prof is not None:
                    prof.disable()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        out = {"sim_s": s["duration_s"], "wall_s": wall, "cpu_s": cpu, "ticks": s["ticks"],
               "faults": len(s["faults"]), "solves": s["virtual_wrist"]["plant_solves"]}
        if prof is not None:
            out["profile_s"] = split_profile(pstats.Stats(prof).stats)  # type: ignore[attr-defined]
        return out


def _motion(host: Any, clock: Any, seconds: float, rate_hz: float) -> int:
    from wristctl.canbus.odrive import AxisState
    try:
        from wristctl.canbus.odrive import commands
    except ImportError:  # a baseline from before the codec package: one odrive module
        from wristctl.canbus import odrive as commands

    for n in (1, 2, 3):
        host.send(commands.encode_set_axis_state(n, AxisState.CLOSED_LOOP_CONTROL))
    dt = 1.0 / rate_hz
    received = 0
    k = 0
    while k * dt < seconds:
        t = k * dt
        w = 2.0 * math.pi * 0.25
        theta = 0.5 * math.sin(w * t)
        turns = theta / (2.0 * math.pi)
        vel = 0.5 * w * math.cos(w * t) / (2.0 * math.pi)
        host.send(commands.encode_set_input_pos(1, turns, vel, 0.0))
        host.send(commands.encode_set_input_pos(2, -turns, -vel, 0.0))
        host.send(commands.encode_set_input_pos(3, 1.5 * min(t, 1.0), 0.0, 0.0))
        k += 1
        clock.sleep_until(k * dt)
        while host.recv(timeout=0.0) is not None:
            received += 1
    return received


def scripted_case(bus_kind: str, seconds: float, rate_hz: float) -> dict[str, Any]:
    """One scripted-host run on ``bus_kind`` (one of :data:`BUSES`)."""
    import can

    from wristctl.clock import SimClock
    from wristctl.sim import SimMedium, VirtualWrist
    from wristctl.sim.loopback import LoopbackChannel

    clock = SimClock()
    medium = None
    if bus_kind == "virtual":
        channel = f"bench-{uuid.uuid4().hex}"
        host = can.Bus(interface="virtual", channel=channel)
        wbus = can.Bus(interface="virtual", channel=channel)
    elif bus_kind == "loopback":
        lc = LoopbackChannel("bench")
        host, wbus = lc.connect(), lc.connect()
    else:
        medium = SimMedium(clock, 1_000_000, stuffing="actual")
        host, wbus = medium.connect(), medium.connect()
    with host, wbus:
        wrist = VirtualWrist(wbus, clock=clock)
        solves0 = wrist.plant.solves
        with wrist:
            start, c0 = time.perf_counter(), time.process_time()
            received = _motion(host, clock, seconds, rate_hz)
            wall, cpu = time.perf_counter() - start, time.process_time() - c0
        c = wrist.counters
        out: dict[str, Any] = {
            "bus": bus_kind, "sim_s": seconds, "host_rate_hz": rate_hz,
            "wall_s": wall, "sim_s_per_wall_s": seconds / wall,
            "cpu_s": cpu, "cpu_us_per_sim_ms": cpu / seconds * 1e3,
            "solves": wrist.plant.solves - solves0,
            "frames": c.rx + c.tx, "frames_per_wall_s": (c.rx + c.tx) / wall,
            "host_received": received,
        }
        if medium is not None:
            s = medium.stats()
            out.update(bus_load=s.load, mean_queue_delay_s=s.mean_queue_delay_s,
                       max_queue_delay_s=s.max_queue_delay_s)
    return out


def worker(inp: IO[str], out: IO[str]) -> int:
    """Answer one JSON request per line of ``inp`` with one JSON line on ``out``.

    Requests: ``{"op": "hello"}`` (which wristctl this is), ``{"op": "prepare",
    "scene", "rate_hz"}``, ``{"op": "scene", "profile"}``, ``{"op": "scripted", "bus",
    "seconds", "rate_hz"}``, ``{"op": "quit"}``.  A case the tree cannot run (a
    public name it lacks) answers ``{"error": ...}``.
    """
    scene: Scene | None = None
    for line in inp:
        req = json.loads(line)
        op = req["op"]
        if op == "quit":
            return 0
        try:
            if op == "hello":
                import wristctl

                reply: dict[str, Any] = {"wristctl": str(Path(wristctl.__file__).parent)}
            elif op == "prepare":
                scene = Scene(req["scene"], req["rate_hz"])
                reply = {"ok": True}
            elif op == "scene":
                if scene is None:
                    raise RuntimeError("'scene' before 'prepare'")
                reply = scene.run(profile=req["profile"])
            elif op == "scripted":
                reply = scripted_case(req["bus"], req["seconds"], req["rate_hz"])
            else:
                raise ValueError(f"unknown request {op!r}")
        except MISSING as e:
            reply = {"error": f"{type(e).__name__}: {e}"}
        out.write(json.dumps(reply) + "\n")
        out.flush()
    return 0


# ---------------------------------------------------------- the parent: trees and workers
class Worker:
    """A ``--worker`` subprocess on one tree's ``src/``."""

    def __init__(self, tree: Path) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), "--worker"],
            env=tree_env(tree), cwd=str(tree), stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            text=True)

    def ask(self, **req: Any) -> dict[str, Any]:
        """Send one request; its answer."""
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(json.dumps(req) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the worker stopped (exit {self.proc.wait()}) on {req}")
        return json.loads(line)

    def close(self) -> None:
        """Ask the worker to quit and wait for it."""
        if self.proc.poll() is None:
            assert self.proc.stdin is not None
            with contextlib.suppress(BrokenPipeError):
                self.proc.stdin.write(json.dumps({"op": "quit"}) + "\n")
                self.proc.stdin.close()
            self.proc.wait(timeout=60)


@contextlib.contextmanager
def workers(baseline: str | None) -> Iterator[tuple[dict[str, Worker], dict[str, Path]]]:
    """A worker on this tree (``"tree"``) and, with ``baseline``, one on that commit;
    and the trees' folders."""
    with contextlib.ExitStack() as stack:
        trees = {"tree": ROOT}
        if baseline:
            trees[baseline] = stack.enter_context(checkout(baseline))
        ws: dict[str, Worker] = {}
        for name, tree in trees.items():
            ws[name] = Worker(tree)
            stack.callback(ws[name].close)
        yield ws, trees


def _median_run(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The run of median CPU time (one consistent row), or the first error."""
    ok = [r for r in runs if "error" not in r]
    if not ok:
        return runs[0]
    return sorted(ok, key=lambda r: r["cpu_s"])[len(ok) // 2]


def part1(ws: dict[str, Worker], scene: str, repeat: int, rate: float | None
          ) -> dict[str, Any]:
    """End-to-end medians per tree (interleaved) and one profiled split each."""
    prep = {n: w.ask(op="prepare", scene=scene, rate_hz=rate) for n, w in ws.items()}
    runs: dict[str, list[dict[str, Any]]] = {n: [] for n in ws}
    for _ in range(repeat):
        for n, w in ws.items():
            runs[n].append(w.ask(op="scene", profile=False) if "error" not in prep[n]
                           else prep[n])
    out: dict[str, Any] = {"scene": scene, "runs": runs, "median": {}, "split_us_per_ms": {}}
    for n, w in ws.items():
        if "error" in prep[n]:
            out["median"][n] = out["split_us_per_ms"][n] = {"error": prep[n]["error"]}
            continue
        sim_s = runs[n][0]["sim_s"]
        wall = statistics.median(r["wall_s"] for r in runs[n])
        cpu = statistics.median(r["cpu_s"] for r in runs[n])
        out["median"][n] = {"sim_s": sim_s, "wall_s": wall, "cpu_s": cpu,
                            "realtime_factor": sim_s / wall, "cpu_realtime_factor": sim_s / cpu,
                            "cpu_us_per_sim_ms": cpu / sim_s * 1e3}
        prof = w.ask(op="scene", profile=True)["profile_s"]
        total = sum(prof.values())
        per_ms = out["median"][n]["cpu_us_per_sim_ms"]
        split = {p: prof[p] / total * per_ms for p in PARTS}
        split["sim total"] = sum(split[p] for p in SIM_PARTS)
        split["total"] = per_ms
        out["split_us_per_ms"][n] = split
    out["paired"] = {base: paired_ratios(runs["tree"], runs[base])
                     for base in list(ws)[1:] if "error" not in prep["tree"]
                     and "error" not in prep[base]}
    return out


def paired_ratios(tree: list[dict[str, Any]], base: list[dict[str, Any]]) -> dict[str, Any]:
    """The CPU ratio tree/baseline of each interleaved pair of runs, summarised.

    On a machine whose speed drifts, a pair (two runs a second apart) shares the
    drift that the two medians do not: the pairs' quartiles say how far the ratio of
    medians can be trusted.
    """
    r = sorted(t["cpu_s"] / b["cpu_s"] for t, b in zip(tree, base, strict=True))
    q1, _, q3 = statistics.quantiles(r, n=4) if len(r) > 1 else (r[0],) * 3
    return {"pairs": len(r), "median": statistics.median(r), "q1": q1, "q3": q3,
            "min": r[0], "max": r[-1], "ratios": r}


def part2(ws: dict[str, Worker], seconds: float, rate_hz: float, repeat: int
          ) -> list[dict[str, Any]]:
    """Per bus and tree, the median-CPU run of ``repeat`` interleaved runs."""
    rows = []
    for kind in BUSES:
        runs: dict[str, list[dict[str, Any]]] = {n: [] for n in ws}
        for _ in range(repeat):
            for n, w in ws.items():
                runs[n].append(w.ask(op="scripted", bus=kind, seconds=seconds, rate_hz=rate_hz))
        for n in ws:
            rows.append({"tree": n, "bus": kind, **_median_run(runs[n])})
    return rows


# ----------------------------------------------------------------- 3. end to end
def _cli_run(tree: Path, scene: str) -> dict[str, Any]:
    """One ``python -m wristctl run <scene> --json`` on ``tree``: wall, CPU, summary."""
    import resource

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "wristctl", "run", scene, "--json"],
                         env=tree_env(tree), cwd=str(tree), capture_output=True, text=True,
                         check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode != 0:
        return {"error": f"exit {out.returncode}: {out.stderr.strip().splitlines()[-1:]}"}
    summary = json.loads(out.stdout)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": wall, "cpu_s": cpu, "sim_s": summary["duration_s"],
            "state": summary.get("final_state"), "backend": summary.get("statics_backend")}


def part3_e2e(trees: dict[str, Path], scene: str, runs: int) -> dict[str, Any]:
    """Per tree, ``runs`` fresh command-line runs interleaved after one warm-up each."""
    for tree in trees.values():
        _cli_run(tree, scene)  # fills the limit-search and path caches of the tree
    got: dict[str, list[dict[str, Any]]] = {n: [] for n in trees}
    for _ in range(runs):
        for n, tree in trees.items():
            got[n].append(_cli_run(tree, scene))
    med: dict[str, Any] = {}
    for n, rs in got.items():
        ok = [r for r in rs if "error" not in r]
        if not ok:
            med[n] = {"error": rs[0]["error"]}
            continue
        sim_s = ok[0]["sim_s"]
        wall = statistics.median(r["wall_s"] for r in ok)
        cpu = statistics.median(r["cpu_s"] for r in ok)
        med[n] = {"sim_s": sim_s, "wall_s": wall, "cpu_s": cpu, "best_wall_s": min(
            r["wall_s"] for r in ok), "realtime_factor": sim_s / wall,
            "cpu_realtime_factor": sim_s / cpu, "backend": ok[0]["backend"], "runs": len(ok)}
    return {"scene": scene, "runs": got, "median": med}


def print_part3(p: dict[str, Any], names: list[str], runs: int) -> None:
    """The end-to-end table, with a ratio row per baseline."""
    print(f"\n3. python -m wristctl run {p['scene']} --json, fresh interpreters, medians of "
          f"{runs}, interleaved (after one warm-up run each)")
    print(f"{'tree':14s} {'wall s':>7s} {'best s':>7s} {'x real':>7s} {'cpu s':>7s} "
          f"{'x real cpu':>10s}  backend")
    med = p["median"]
    _print_rows(med, names, lambda m: (
        f"{m['wall_s']:7.2f} {m['best_wall_s']:7.2f} {m['realtime_factor']:7.1f} "
        f"{m['cpu_s']:7.2f} {m['cpu_realtime_factor']:10.1f}  {m['backend']}"))
    for base in names[1:]:
        t, b = med["tree"], med[base]
        if "error" not in t and "error" not in b:
            print(f"{'tree/' + base:14s} {_ratio(t['wall_s'], b['wall_s']):>7s} "
                  f"{_ratio(t['best_wall_s'], b['best_wall_s']):>7s} {'':7s} "
                  f"{_ratio(t['cpu_s'], b['cpu_s']):>7s}   (< 1: this tree is faster)")


# ----------------------------------------------------------------- 4. three drives at once
def part4(number: int = 20000) -> dict[str, float]:
    """µs per sub-step of the position/velocity cascade for three axes: scalar Python
    (as the drive models run it), 3-element numpy arrays, and a numba kernel called
    from Python (its dispatch included), on the same numbers."""
    import timeit

    import numpy as np

    g, vg, ki, vl, lim, b, ld, j, h = 40.0, 0.19, 5.7, 20.0, 0.83, 5e-4, 0.01, 6.28e-4, 1e-3
    pos, vel, integ, sp = [0.1, 0.2, 0.3], [0.0, 0.1, -0.1], [0.0, 0.0, 0.0], [0.11, 0.19, 0.3]

    def scalar() -> None:
        for i in range(3):
            v_cmd = g * (sp[i] - pos[i])
            v_cmd = v_cmd if v_cmd < vl else vl
            v_cmd = v_cmd if v_cmd > -vl else -vl
            v_err = v_cmd - vel[i]
            tau = vg * v_err + integ[i]
            if tau > lim or tau < -lim:
                tau = math.copysign(lim, tau)
            else:
                integ[i] += ki * v_err * h
            vel[i] += (tau - ld - b * vel[i]) / j * h
            pos[i] += vel[i] * h

    st = np.array([pos, vel, integ, sp])

    def vector() -> None:
        v_cmd = np.clip(g * (st[3] - st[0]), -vl, vl)
        v_err = v_cmd - st[1]
        tau = vg * v_err + st[2]
        sat = np.abs(tau) > lim
        tau = np.where(sat, np.copysign(lim, tau), tau)
        st[2] += np.where(sat, 0.0, ki * v_err * h)
        st[1] += (tau - ld - b * st[1]) / j * h
        st[0] += st[1] * h

    out = {"scalar_us": 0.0, "numpy_us": 0.0}
    cases: list[tuple[str, Callable[[], None]]] = [("scalar_us", scalar), ("numpy_us", vector)]
    try:
        import numba

        @numba.njit(cache=False)
        def _kernel(st: Any, p: Any) -> None:  # pragma: no cover - compiled
            for i in range(3):
                v_cmd = p[0] * (st[3, i] - st[0, i])
                v_cmd = v_cmd if v_cmd < p[3] else p[3]
                v_cmd = v_cmd if v_cmd > -p[3] else -p[3]
                v_err = v_cmd - st[1, i]
                tau = p[1] * v_err + st[2, i]
                if tau > p[4] or tau < -p[4]:
                    tau = math.copysign(p[4], tau)
                else:
                    st[2, i] += p[2] * v_err * p[8]
                st[1, i] += (tau - p[6] - p[5] * st[1, i]) / p[7] * p[8]
                st[0, i] += st[1, i] * p[8]

        params = np.array([g, vg, ki, vl, lim, b, ld, j, h])
        _kernel(st, params)  # compile
        out["numba_us"] = 0.0
        cases.append(("numba_us", lambda: _kernel(st, params)))
    except ImportError:
        pass
    for key, f in cases:
        out[key] = min(timeit.repeat(f, number=number, repeat=5)) / number * 1e6
    return out



def _print_rows(med: dict[str, dict[str, Any]], names: list[str],
                cells: Callable[[dict[str, Any]], str]) -> None:
    """One row per tree: its name and ``cells`` of its medians, or the error it had."""
    for n in names:
        m = med[n]
        print(f"{n[:14]:14s} " + (f"{'-':>7s}  ({m['error']})" if "error" in m else cells(m)))


def _ratio(a: float, b: float) -> str:
    """``a / b``, or "-" where b is below what the tables show (0.05)."""
    return f"{a / b:.2f}" if abs(b) >= 0.05 else "-"


def print_part1(p1: dict[str, Any], names: list[str], repeat: int) -> None:
    """The end-to-end table, the split and, with a baseline, the ratios."""
    med = p1["median"]
    sim_s = next((m["sim_s"] for m in med.values() if "error" not in m), float("nan"))
    print(f"\n1. run_scene {p1['scene']} ({sim_s:.2f} s simulated), medians of {repeat}, "
          "interleaved")
    print(f"{'tree':14s} {'wall s':>7s} {'x real':>7s} {'cpu s':>7s} {'x real cpu':>10s} "
          f"{'cpu us/sim ms':>13s}")
    _print_rows(med, names, lambda m: (
        f"{m['wall_s']:7.2f} {m['realtime_factor']:7.1f} {m['cpu_s']:7.2f} "
        f"{m['cpu_realtime_factor']:10.1f} {m['cpu_us_per_sim_ms']:13.1f}"))
    cols = [*PARTS, "sim total", "total"]
    print("\n   split (cProfile shares x the median cpu time), us per simulated ms")
    print(f"{'tree':14s} " + " ".join(f"{c[:10]:>10s}" for c in cols))
    for n in names:
        sp = p1["split_us_per_ms"][n]
        if "error" not in sp:
            print(f"{n[:14]:14s} " + " ".join(f"{sp[c]:10.1f}" for c in cols))
    for base in names[1:]:
        t, b = p1["split_us_per_ms"]["tree"], p1["split_us_per_ms"][base]
        if "error" in t or "error" in b:
            continue
        print(f"{'tree/' + base:14s} " + " ".join(f"{_ratio(t[c], b[c]):>10s}" for c in cols)
              + "   (cpu per simulated ms: < 1 means this tree is cheaper)")
    for base, pr in p1.get("paired", {}).items():
        print(f"   tree/{base} cpu, pair by pair ({pr['pairs']} interleaved pairs): median "
              f"{pr['median']:.3f}, quartiles {pr['q1']:.3f}-{pr['q3']:.3f}, range "
              f"{pr['min']:.3f}-{pr['max']:.3f}")


def print_part2(rows: list[dict[str, Any]], names: list[str], seconds: float, rate: float,
                repeat: int) -> None:
    """The scripted host's table, with a ratio row per bus when there is a baseline."""
    print(f"\n2. scripted host: {seconds:g} s of simulated motion at {rate:g} Hz, "
          f"median-cpu run of {repeat}, interleaved")
    print(f"{'bus':8s} {'tree':14s} {'wall s':>7s} {'sim s/wall s':>12s} {'cpu us/sim ms':>13s} "
          f"{'solves':>7s} {'frames':>7s} {'frames/s':>9s} {'load':>6s} {'max queue us':>12s}")
    by = {(r["bus"], r["tree"]): r for r in rows}
    for kind in BUSES:
        for n in names:
            r = by[(kind, n)]
            if "error" in r:
                print(f"{kind:8s} {n[:14]:14s} {'-':>7s}  ({r['error']})")
                continue
            load = f"{r['bus_load']:.1%}" if "bus_load" in r else "-"
            q = f"{r['max_queue_delay_s'] * 1e6:.0f}" if "max_queue_delay_s" in r else "-"
            print(f"{kind:8s} {n[:14]:14s} {r['wall_s']:7.2f} {r['sim_s_per_wall_s']:12.2f} "
                  f"{r['cpu_us_per_sim_ms']:13.1f} {r['solves']:7d} {r['frames']:7d} "
                  f"{r['frames_per_wall_s']:9.0f} {load:>6s} {q:>12s}")
        for base in names[1:]:
            t, b = by[(kind, "tree")], by[(kind, base)]
            if "error" not in t and "error" not in b:
                print(f"{kind:8s} {'tree/' + base:14s} {'':7s} "
                      f"{_ratio(t['sim_s_per_wall_s'], b['sim_s_per_wall_s']):>12s} "
                      f"{_ratio(t['cpu_us_per_sim_ms'], b['cpu_us_per_sim_ms']):>13s}")


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the tables, write the JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="square",
                    help="part 1's scene: a built-in name or a scene file (default square)")
    ap.add_argument("--scene-rate", type=float, default=None,
                    help="controller rate of part 1 [Hz] (default from controller.yaml)")
    ap.add_argument("--repeat", type=int, default=3,
                    help="runs per tree and case, medians reported (default 3)")
    ap.add_argument("--seconds", type=float, default=20.0,
                    help="simulated motion of part 2 [s] (default 20)")
    ap.add_argument("--rate", type=float, default=500.0,
                    help="host setpoint rate of part 2 [Hz] (default 500)")
    ap.add_argument("--substep-calls", type=int, default=20000,
                    help="timed calls per variant in part 3 (default 20000)")
    ap.add_argument("--e2e-runs", type=int, default=5,
                    help="fresh command-line runs per tree in part 3 (default 5; 0 skips it)")
    ap.add_argument("--baseline", metavar="REV", default=None,
                    help="also measure this commit (e.g. main), checked out in a temporary "
                         "git worktree, interleaved in the same run (default: none, this "
                         "tree alone)")
    ap.add_argument("--out", type=Path, default=Path("bench-results/sim.json"), help="JSON output")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:  # requests on stdin; anything else printed goes to stderr
        proto, sys.stdout = sys.stdout, sys.stderr
        try:
            return worker(sys.stdin, proto)
        finally:
            sys.stdout = proto
    if args.e2e_runs < 0:
        ap.error(f"--e2e-runs must be at least 0, got {args.e2e_runs}")
    for name in ("repeat", "substep_calls"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be at least 1, got {getattr(args, name)}")
    for name in ("seconds", "rate"):
        if not getattr(args, name) > 0:
            ap.error(f"--{name} must be > 0, got {getattr(args, name)}")
    if Path(args.scene).is_file():  # the workers run in their trees' folders
        args.scene = str(Path(args.scene).resolve())
    if args.baseline:
        try:
            base_commit = short_commit(args.baseline)
        except ValueError as e:
            ap.error(str(e))

    with workers(args.baseline) as (ws, trees):
        names = list(ws)
        where = {n: w.ask(op="hello")["wristctl"] for n, w in ws.items()}
        print(f"{platform.processor() or platform.machine()}, Python "
              f"{platform.python_version()}; "
              + "; ".join(f"{n} = {where[n]}" + (f" ({base_commit})" if n != "tree" else "")
                          for n in names))
        p1 = part1(ws, args.scene, args.repeat, args.scene_rate)
        print_part1(p1, names, args.repeat)
        rows = part2(ws, args.seconds, args.rate, args.repeat)
        print_part2(rows, names, args.seconds, args.rate, args.repeat)
        p3 = part3_e2e(trees, args.scene, args.e2e_runs) if args.e2e_runs else None
        if p3 is not None:
            print_part3(p3, names, args.e2e_runs)
    p4 = part4(args.substep_calls)
    print("\n4. one sub-step of the cascade for three axes, us: "
          + ", ".join(f"{k.removesuffix('_us')} {v:.2f}" for k, v in p4.items())
          + " (numba: the state already in arrays, dispatch included; the models would "
          "also pay to move their state in and out)")
    doc = {"python": sys.version.split()[0], "machine": platform.machine(),
           "baseline": args.baseline, "baseline_commit": base_commit if args.baseline else None,
           "trees": where, "run_scene": p1, "scripted": rows, "end_to_end": p3,
           "three_axis_substep_us": p4}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
