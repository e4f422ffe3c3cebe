#!/usr/bin/env python3
"""Benchmark the virtual wrist on the simulated clock, today's path beside the old one.

Two parts, each run for the reference stepping (``tools/sim_baseline.py``) and
today's, interleaved in one process (the machine is noisy: medians and ratios), and
a third that times one sub-step of the drives' cascade for three axes as scalar
Python, 3-element numpy arrays and a numba kernel:

1. ``run_scene`` of a built-in scene (``--scene``, default square) on the built-in
   virtual wrist, as ``wristctl run`` does: wall time and the factor faster than real
   time, end to end; then one instrumented run of each that splits the wall time
   into the simulator's parts (drive models, loopback, plant, motion capture, the
   wrist's own scheduling) and the rest (the controller), in µs per simulated ms;
2. a scripted host (Set_Input_Pos to the three drives at ``--rate`` Hz, M1/M2
   ±0.5 rad at 0.25 Hz, M3 ramping 3 mm in the first second) for ``--seconds`` of
   simulated time on the loopback channel ``wristctl run`` uses (the host costs
   little here, so this is nearly the simulator alone), on python-can's ``virtual``
   interface and on the timing-model
   :class:`SimMedium` at 1 Mbit/s: simulated seconds per wall second, equilibrium
   solves, frames per wall second and, for the medium, bus load and queueing delay.

The instrumentation wraps the methods it times (about half a microsecond per call),
so its µs are a little high; the end-to-end factors come from runs without it.  A
lighter figure of the simulator alone, in both parts: the time spent inside the
wrist's pump (``VirtualWrist._tick``: receiving, the drives, the plant, motion
capture, scheduling and the sends into the channel), one ``perf_counter`` wrapper
per pump call, scaled by the run's CPU / wall time as the split is (``process_time``
is a system call here, over a microsecond: a fifth of the simulator's own time);
in part 1 a separate run per path, in part 2 every run.
Prints tables and writes JSON.

Usage: ``python tools/bench_sim.py [--scene square] [--repeat 3] [--seconds 20]
[--rate 500] [--out FILE]``
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import platform
import statistics
import sys
import time
import uuid
from collections import defaultdict
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import can

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sim_baseline import OldLoopbackChannel, OldVirtualWrist, baseline
from wristctl.canbus import odrive
from wristctl.canbus.odrive import AxisState
from wristctl.clock import SimClock
from wristctl.sim import SimMedium, VirtualWrist
from wristctl.sim.loopback import LoopbackChannel

PATHS = ("old", "new")
PARTS = ("drives", "loopback", "plant", "mocap", "wrist")


@contextlib.contextmanager
def _path(which: str) -> Iterator[None]:
    with baseline() if which == "old" else contextlib.nullcontext():
        yield


# ----------------------------------------------------------------- 1. run_scene
class Probe:
    """Exclusive wall time per part of the methods it wraps (nested calls subtracted)."""

    def __init__(self) -> None:
        self.s: dict[str, float] = defaultdict(float)
        self._stack: list[float] = []

    def wrap(self, obj: object, attr: str, part: str) -> None:
        """Time ``obj.attr`` (an instance attribute shadows the method) as ``part``."""
        f = getattr(obj, attr)
        stack, acc, clock = self._stack, self.s, time.perf_counter

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = clock()
            stack.append(0.0)
            try:
                return f(*args, **kwargs)
            finally:
                dt = clock() - t0
                acc[part] += dt - stack.pop()
                if stack:
                    stack[-1] += dt

        setattr(obj, attr, timed)

    def install(self, wrist: VirtualWrist) -> None:
        """Wrap the virtual wrist's parts and both loopback endpoints."""
        self.wrap(wrist, "_tick", "wrist")
        for d in wrist.drives.values():
            self.wrap(d, "advance", "drives")
            self.wrap(d, "handle", "drives")  # the old wrist's entry
            self.wrap(d, "handle_owned", "drives")  # today's
        self.wrap(wrist, "_update_plant", "plant")
        self.wrap(wrist.mocap, "capture", "mocap")
        channel = wrist.bus._channel
        self.wrap(channel, "_deliver", "loopback")
        for bus in channel._buses:
            self.wrap(bus, "recv", "loopback")


class PumpTimer:
    """Wall time spent inside a virtual wrist's pump (``_tick``), one wrapper per call."""

    def __init__(self) -> None:
        self.wall_s = 0.0
        self.calls = 0

    def install(self, wrist: VirtualWrist) -> None:
        """Wrap ``wrist._tick`` (an instance attribute shadows the method)."""
        f, clock = wrist._tick, time.perf_counter

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = clock()
            try:
                return f(*args, **kwargs)
            finally:
                self.wall_s += clock() - t0
                self.calls += 1

        wrist._tick = timed  # type: ignore[method-assign]

    def cpu_us_per_sim_ms(self, wall_s: float, cpu_s: float, sim_s: float) -> float:
        """The pump's share of the run's wall time ``wall_s`` times its CPU time
        ``cpu_s``, per simulated ms of ``sim_s`` [µs]."""
        return self.wall_s / wall_s * cpu_s / sim_s * 1e3


def run_scene_case(which: str, prepared: Any, scene: str, rate: float | None,
                   probe: Probe | PumpTimer | None = None) -> dict[str, Any]:
    """One ``run_scene`` on the built-in virtual wrist with the ``which`` simulator."""
    from wristctl.control.session import open_scene

    with _path(which):
        t0, c0 = time.perf_counter(), time.process_time()
        with open_scene(scene, prepared=prepared, rate_hz=rate) as run:
            if probe is not None:
                probe.install(run.rig.wrist)
            s = run.run(handle_signals=False)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    out = {"path": which, "sim_s": s["duration_s"], "wall_s": wall, "cpu_s": cpu,
           "realtime_factor": s["duration_s"] / wall,
           "cpu_realtime_factor": s["duration_s"] / cpu, "ticks": s["ticks"],
           "faults": len(s["faults"]), "solves": s["virtual_wrist"]["plant_solves"]}
    if isinstance(probe, PumpTimer):
        out["pump_cpu_us_per_sim_ms"] = probe.cpu_us_per_sim_ms(wall, cpu, s["duration_s"])
    return out


def part1(scene: str, repeat: int, rate: float | None) -> dict[str, Any]:
    """End-to-end factors (medians) and the instrumented split, old and new."""
    from wristctl.control.session import prepare

    prepared = prepare(scene, table_progress=False)
    for which in PATHS:  # warm both (imports, kernel cache, first-run allocations)
        run_scene_case(which, prepared, scene, rate)
    runs: dict[str, list[dict[str, Any]]] = {w: [] for w in PATHS}
    for _ in range(repeat):
        for which in PATHS:
            runs[which].append(run_scene_case(which, prepared, scene, rate))
    out: dict[str, Any] = {"scene": scene, "runs": runs, "median": {}, "split_us_per_ms": {},
                           "pump_cpu_us_per_sim_ms": {}}
    for which in PATHS:
        walls = [r["wall_s"] for r in runs[which]]
        cpus = [r["cpu_s"] for r in runs[which]]
        sim_s = runs[which][0]["sim_s"]
        out["median"][which] = {"wall_s": statistics.median(walls),
                                "cpu_s": statistics.median(cpus),
                                "realtime_factor": sim_s / statistics.median(walls),
                                "cpu_realtime_factor": sim_s / statistics.median(cpus),
                                "cpu_us_per_sim_ms": statistics.median(cpus) / sim_s * 1e3}
    for which in PATHS:
        probe = Probe()
        r = run_scene_case(which, prepared, scene, rate, probe)
        # The probe's wall-clock shares, scaled to the median CPU time of the plain
        # runs: on a shared machine wall time also counts waiting for a core.
        per_ms = out["median"][which]["cpu_us_per_sim_ms"] / r["wall_s"]
        split = {p: probe.s[p] * per_ms for p in PARTS}
        split["sim total"] = sum(split.values())
        split["rest (controller)"] = r["wall_s"] * per_ms - split["sim total"]
        split["total"] = r["wall_s"] * per_ms
        out["split_us_per_ms"][which] = split
    for which in PATHS:
        pumps = [run_scene_case(which, prepared, scene, rate, PumpTimer())
                 for _ in range(repeat)]
        out["pump_cpu_us_per_sim_ms"][which] = statistics.median(
            r["pump_cpu_us_per_sim_ms"] for r in pumps)
    return out


# ----------------------------------------------------------------- 2. scripted host
def _motion(host: can.BusABC, clock: SimClock, seconds: float, rate_hz: float) -> int:
    for n in (1, 2, 3):
        host.send(odrive.encode_set_axis_state(n, AxisState.CLOSED_LOOP_CONTROL))
    dt = 1.0 / rate_hz
    received = 0
    k = 0
    while k * dt < seconds:
        t = k * dt
        w = 2.0 * math.pi * 0.25
        theta = 0.5 * math.sin(w * t)
        turns = theta / (2.0 * math.pi)
        vel = 0.5 * w * math.cos(w * t) / (2.0 * math.pi)
        host.send(odrive.encode_set_input_pos(1, turns, vel, 0.0))
        host.send(odrive.encode_set_input_pos(2, -turns, -vel, 0.0))
        host.send(odrive.encode_set_input_pos(3, 1.5 * min(t, 1.0), 0.0, 0.0))
        k += 1
        clock.sleep_until(k * dt)
        while host.recv(timeout=0.0) is not None:
            received += 1
    return received


def scripted_case(which: str, bus_kind: str, seconds: float, rate_hz: float) -> dict[str, Any]:
    """One scripted-host run; returns its measurements."""
    clock = SimClock()
    medium = None
    if bus_kind == "virtual":
        channel = f"bench-{uuid.uuid4().hex}"
        host = can.Bus(interface="virtual", channel=channel)
        wbus = can.Bus(interface="virtual", channel=channel)
    elif bus_kind == "loopback":
        lc = (OldLoopbackChannel if which == "old" else LoopbackChannel)("bench")
        host, wbus = lc.connect(), lc.connect()
    else:
        medium = SimMedium(clock, 1_000_000, stuffing="actual")
        host, wbus = medium.connect(), medium.connect()
    cls = OldVirtualWrist if which == "old" else VirtualWrist
    with host, wbus:
        wrist = cls(wbus, clock=clock)
        pump = PumpTimer()
        pump.install(wrist)
        solves0 = wrist.plant.solves
        with wrist:
            start, c0 = time.perf_counter(), time.process_time()
            received = _motion(host, clock, seconds, rate_hz)
            wall, cpu = time.perf_counter() - start, time.process_time() - c0
        c = wrist.counters
        out: dict[str, Any] = {
            "path": which, "bus": bus_kind, "sim_s": seconds, "host_rate_hz": rate_hz,
            "wall_s": wall, "sim_s_per_wall_s": seconds / wall,
            "cpu_s": cpu, "cpu_us_per_sim_ms": cpu / seconds * 1e3,
            "pump_cpu_us_per_sim_ms": pump.cpu_us_per_sim_ms(wall, cpu, seconds),
            "solves": wrist.plant.solves - solves0,
            "solves_per_wall_s": (wrist.plant.solves - solves0) / wall,
            "frames": c.rx + c.tx, "frames_per_wall_s": (c.rx + c.tx) / wall,
            "host_received": received,
        }
        if medium is not None:
            s = medium.stats()
            out.update(bus_load=s.load, mean_queue_delay_s=s.mean_queue_delay_s,
                       max_queue_delay_s=s.max_queue_delay_s)
    return out


def part2(seconds: float, rate_hz: float, repeat: int) -> list[dict[str, Any]]:
    """Medians over ``repeat`` interleaved runs of each path and bus."""
    rows = []
    for kind in ("loopback", "virtual", "medium"):
        runs: dict[str, list[dict[str, Any]]] = {w: [] for w in PATHS}
        for _ in range(repeat):
            for which in PATHS:
                runs[which].append(scripted_case(which, kind, seconds, rate_hz))
        for which in PATHS:
            rs = sorted(runs[which], key=lambda r: r["cpu_s"])
            rows.append(rs[len(rs) // 2])
    return rows


# ----------------------------------------------------------------- 3. three drives at once
def part3(number: int = 20000) -> dict[str, float]:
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


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the tables, write the JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="square", help="built-in scene of part 1")
    ap.add_argument("--scene-rate", type=float, default=None,
                    help="controller rate of part 1 [Hz] (default from controller.yaml)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per path (medians)")
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated motion of part 2 [s]")
    ap.add_argument("--rate", type=float, default=500.0, help="host setpoint rate of part 2 [Hz]")
    ap.add_argument("--out", type=Path, default=Path("bench-results/sim.json"), help="JSON output")
    args = ap.parse_args(argv)
    print(f"{platform.processor() or platform.machine()}, Python {platform.python_version()}; "
          f"old = the reference stepping of tools/sim_baseline.py, new = the simulator")

    p1 = part1(args.scene, args.repeat, args.scene_rate)
    old, new = p1["median"]["old"], p1["median"]["new"]
    print(f"\n1. run_scene {args.scene} ({p1['runs']['new'][0]['sim_s']:.2f} s simulated), "
          f"medians of {args.repeat}")
    print(f"{'path':5s} {'wall s':>7s} {'x real':>7s} {'cpu s':>7s} {'x real cpu':>10s} "
          f"{'cpu us/sim ms':>13s}")
    for which, m in (("old", old), ("new", new)):
        print(f"{which:5s} {m['wall_s']:7.2f} {m['realtime_factor']:7.1f} {m['cpu_s']:7.2f} "
              f"{m['cpu_realtime_factor']:10.1f} {m['cpu_us_per_sim_ms']:13.1f}")
    print(f"new/old: {new['realtime_factor'] / old['realtime_factor']:.2f}x wall, "
          f"{new['cpu_realtime_factor'] / old['cpu_realtime_factor']:.2f}x cpu")
    cols = [*PARTS, "sim total", "rest (controller)", "total"]
    print("\n   split (one instrumented run's shares x the median cpu time), "
          "us per simulated ms")
    print(f"{'path':5s} " + " ".join(f"{c:>9s}" for c in
                                     ("drives", "loopback", "plant", "mocap", "wrist",
                                      "sim", "rest", "total")))
    for which in PATHS:
        sp = p1["split_us_per_ms"][which]
        print(f"{which:5s} " + " ".join(f"{sp[c]:9.1f}" for c in cols))
    so, sn = p1["split_us_per_ms"]["old"]["sim total"], p1["split_us_per_ms"]["new"]["sim total"]
    print(f"simulator's own cost new/old: {sn / so:.2f} ({so / sn:.1f}x less)")
    po, pn = p1["pump_cpu_us_per_sim_ms"]["old"], p1["pump_cpu_us_per_sim_ms"]["new"]
    print(f"   inside the wrist's pump (one wrapper per call), medians of {args.repeat}: "
          f"old {po:.1f}, new {pn:.1f} us per simulated ms (new/old {pn / po:.2f})")

    rows = part2(args.seconds, args.rate, args.repeat)
    print(f"\n2. scripted host: {args.seconds:g} s of simulated motion at {args.rate:g} Hz, "
          f"medians of {args.repeat}")
    print(f"{'bus':8s} {'path':4s} {'wall s':>7s} {'sim s/wall s':>12s} {'cpu us/sim ms':>13s} "
          f"{'pump us/ms':>10s} {'solves':>7s} {'frames':>7s} {'frames/s':>9s} {'load':>6s} "
          f"{'max queue us':>12s}")
    for r in rows:
        load = f"{r['bus_load']:.1%}" if "bus_load" in r else "-"
        q = f"{r['max_queue_delay_s'] * 1e6:.0f}" if "max_queue_delay_s" in r else "-"
        print(f"{r['bus']:8s} {r['path']:4s} {r['wall_s']:7.2f} {r['sim_s_per_wall_s']:12.2f} "
              f"{r['cpu_us_per_sim_ms']:13.1f} {r['pump_cpu_us_per_sim_ms']:10.1f} "
              f"{r['solves']:7d} {r['frames']:7d} "
              f"{r['frames_per_wall_s']:9.0f} {load:>6s} {q:>12s}")
    p3 = part3()
    print("\n3. one sub-step of the cascade for three axes, us: "
          + ", ".join(f"{k.removesuffix('_us')} {v:.2f}" for k, v in p3.items())
          + " (numba: the state already in arrays, dispatch included; the models would "
          "also pay to move their state in and out)")
    doc = {"python": sys.version.split()[0], "machine": platform.machine(),
           "run_scene": p1, "scripted": rows, "three_axis_substep_us": p3}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
