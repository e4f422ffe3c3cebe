"""The long run: the conical motion for a long stretch of simulated time.

Checks what an hour on the rig would expose: drift (the final neutral pose against
the model's), non-finite values, and memory growth of the controller and the virtual
wrist together.  ``tools/long_run.py`` runs the full hour; the test suite runs a
short stretch of the same function.
"""

from __future__ import annotations

import dataclasses
import math
import resource
from typing import Any

import numpy as np

from wristctl.scenes import load_scene
from wristctl.session import open_scene, prepare
from wristctl.statics.rotations import angle_between


def _rss_mb() -> float:
    """Current resident set size [MB] (Linux /proc; falls back to the peak)."""
    try:
        with open("/proc/self/statm") as f:
            pages = int(f.read().split()[1])
        return pages * resource.getpagesize() / 1e6
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3


def long_cone(duration_s: float, rate_hz: float = 1000.0,
              warmup_s: float = 60.0) -> dict[str, Any]:
    """Run the cone scene for about ``duration_s`` of simulated time at ``rate_hz``.

    Returns
    -------
    dict
        ``simulated_s``, ``ticks``, ``faults``, ``final_pose_error_deg`` (measured palm
        orientation at the end, back at neutral, against the model's prediction for
        the same motors), ``finite`` (no NaN in the final state), ``rss_mb`` at the
        end of the warm-up and at the end, ``rss_growth_mb``, and the tick timing.
    """
    base = load_scene("cone")
    assert base.pattern is not None
    cycles = max(1.0, round(duration_s / base.pattern.period_s))
    scene = dataclasses.replace(base, name=f"cone-{duration_s:g}s",
                                pattern=dataclasses.replace(base.pattern, cycles=cycles))
    prepared = prepare(scene)
    rss: dict[str, float] = {}

    def progress(elapsed: float, _total: float, _state: str) -> None:
        if "warm" not in rss and elapsed >= min(warmup_s, 0.5 * duration_s):
            rss["warm"] = _rss_mb()

    with open_scene(scene, prepared=prepared, rate_hz=rate_hz, progress=progress) as run:
        summary = run.run(handle_signals=False)
    rss["end"] = _rss_mb()
    wrist, controller = run.rig.wrist, run.controller
    q_meas = np.asarray(wrist.plant.palm_quaternion, dtype=float)
    q_model = controller.predictor.palm_quaternion(controller._sp_sent)
    final_state = np.concatenate([controller._sp_sent, controller._fb, q_meas])
    return {
        "simulated_s": summary["duration_s"],
        "rate_hz": rate_hz,
        "ticks": summary["ticks"],
        "faults": summary["faults"],
        "final_state": summary["final_state"],
        "final_setpoint": controller._sp_sent.tolist(),
        "final_pose_error_deg": math.degrees(angle_between(q_meas, q_model)),
        "finite": bool(np.all(np.isfinite(final_state))),
        "rss_mb": rss,
        "rss_growth_mb": rss["end"] - rss.get("warm", rss["end"]),
        "tick_compute_s": summary["tick_compute_s"],
        "plant_solves": summary["virtual_wrist"]["plant_solves"],
        "tracking_error_deg": summary["tracking_error_deg"],
    }
