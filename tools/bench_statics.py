#!/usr/bin/env python3
"""Benchmark the statics solver: compiled kernel, numpy reference and scipy, one run.

The kernel (``WRISTCTL_STATICS=numba``, the default) and the numpy reference
(``WRISTCTL_STATICS=numpy``) solve the same cases in the same process, so their ratio
is what counts on a loaded machine; ``model.equilibrium`` is timed (front end
included).

Every solver gets the same energy, the same exact gradient and the same exact Hessian
and stops at the same tolerance (‖force‖∞ ≤ 1e-9 N, ‖moment‖∞ ≤ 1e-10 N·m on each free
body, wristctl's criterion, checked again after the fact).  The peers are set up as
well as we can: their energy, gradient and Hessian come from the compiled kernel's
``evaluate_with_hessian`` (the fastest evaluation of these derivatives there is, so a
ratio measures the solver, not the evaluation), each is warm-started from the same
nearby equilibrium as the kernel, and each stops the moment it meets the criterion.
scipy and MuJoCo work in fixed coordinates (absolute rotation vectors from the start
pose), so the gradient is ours mapped through the SO(3) left Jacobian and the Hessian
is ``Jᵀ H J`` (exact at the solution, where the chain rule's gradient term vanishes).

* scipy ``minimize(method="trust-exact")`` with ``jac`` and ``hess``, stopped by a
  callback at the criterion;
* MuJoCo's ``mujoco.minimize.least_squares`` (optional ``bench`` extra; skipped with a
  message when mujoco is not installed) on the stationarity residual (the mapped
  gradient) with its analytic Jacobian (the mapped Hessian), stopped at the first
  evaluated point that meets the criterion.

``--wrist FILE`` selects the mechanism (default the built-in ``config/wrist.yaml``;
``config/wrist_paper.yaml`` has the body contacts active).

Cases: neutral, tilted, stiff, near the 3 mm limit, horizontal gravity.  "cold" starts
from the assembly pose; "warm" from the equilibrium of inputs 0.05 mm away (one
control tick at 50 mm/s and 1 kHz).  Prints a table and writes JSON.

Usage: ``python tools/bench_statics.py [--wrist FILE] [--repeat N] [--out FILE]``
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from wristctl.statics import WristModel
from wristctl.statics.backend import ENV_VAR, backend_name
from wristctl.statics.energy import evaluate
from wristctl.statics.rotations import (
    matrix_from_quaternion,
    matrix_from_rotation_vector,
    skew,
)
from wristctl.statics.solver import residuals

MM = 1e-3
G_UP = np.array([0.0, 0.0, -9.81])
CASES = {
    "neutral": (np.array([30.0, 30.0, 30.0, 30.0]) * MM, G_UP),
    "tilted": (np.array([24.0, 30.0, 36.0, 30.0]) * MM, G_UP),
    "diagonal": (np.array([26.0, 26.0, 34.0, 34.0]) * MM, G_UP),
    "stiff": (np.array([10.0, 10.0, 10.0, 10.0]) * MM, G_UP),
    "near_3mm_limit": (np.array([2.5, 2.5, 2.5, 2.5]) * MM, G_UP),
    "horizontal_gravity": (np.array([30.0, 30.0, 30.0, 30.0]) * MM, np.array([0.0, -9.81, 0.0])),
}
# Generic (not a symmetric "saddle" pattern, which a rigid palm does not feel at all).
WARM_OFFSET = np.array([0.05, 0.03, -0.04, 0.02]) * MM


def left_jacobian(phi: np.ndarray) -> np.ndarray:
    """SO(3) left Jacobian: exp([φ + δ]) ≈ exp([J_l(φ) δ]) exp([φ])."""
    t = float(np.linalg.norm(phi))
    K = skew(phi)
    if t < 1e-8:
        return np.eye(3) + 0.5 * K
    return np.eye(3) + (1 - np.cos(t)) / t**2 * K + (t - np.sin(t)) / t**3 * (K @ K)


class Evaluation(NamedTuple):
    """Energy [J], gradient and Hessian in the solver's increment coordinates."""

    energy: float
    gradient: np.ndarray
    hessian: np.ndarray


def kernel_evaluation(model: WristModel):
    """``evaluate(r, R, rest, gravity) -> Evaluation`` through the compiled kernel (the
    numpy reference energy when the model runs on the numpy backend)."""
    zero = np.zeros(3)
    solver = model.kernel
    if solver is None:
        def numpy_evaluate(r, R, rest, gravity):
            ev = evaluate(model.geometry, r, R, rest, gravity, zero, zero)
            return Evaluation(ev.energy, ev.gradient, ev.hessian)
        return numpy_evaluate
    from wristctl.statics import kernel

    arrays, palm, kc = solver.arrays, solver.palm, solver.kc

    def kernel_evaluate(r, R, rest, gravity):
        return Evaluation(*kernel.evaluate_with_hessian(
            arrays, palm, kc, np.ascontiguousarray(r), np.ascontiguousarray(R), rest,
            np.asarray(gravity, dtype=float), zero, zero))
    return kernel_evaluate


class ScipyProblem:
    """The same energy in scipy's fixed coordinates x = (r_b, φ_b absolute) per body."""

    def __init__(self, model: WristModel, rest: np.ndarray, gravity: np.ndarray,
                 r0: np.ndarray, R0: np.ndarray) -> None:
        self.model, self.rest, self.gravity = model, rest, gravity
        self.r0, self.R0 = r0, R0
        self.zero = np.zeros(3)
        self._evaluate = kernel_evaluation(model)
        self._cache: tuple[bytes, Evaluation, np.ndarray] | None = None

    def _state(self, x: np.ndarray):
        key = x.tobytes()
        if self._cache is None or self._cache[0] != key:
            s = x.reshape(-1, 6)
            r = self.r0 + s[:, :3]
            R = matrix_from_rotation_vector(s[:, 3:]) @ self.R0
            ev = self._evaluate(r, R, self.rest, self.gravity)
            J = np.zeros((x.size, x.size))
            for b in range(s.shape[0]):
                J[6 * b:6 * b + 3, 6 * b:6 * b + 3] = np.eye(3)
                J[6 * b + 3:6 * b + 6, 6 * b + 3:6 * b + 6] = left_jacobian(s[b, 3:])
            self._cache = (key, ev, J)
        return self._cache[1], self._cache[2]

    def fun(self, x):
        return self._state(x)[0].energy

    def jac(self, x):
        ev, J = self._state(x)
        return J.T @ ev.gradient

    def hess(self, x):
        ev, J = self._state(x)
        return J.T @ ev.hessian @ J

    def final(self, x):
        s = x.reshape(-1, 6)
        return self.r0 + s[:, :3], matrix_from_rotation_vector(s[:, 3:]) @ self.R0


def solve_scipy(model, rest, gravity, r0, R0, method):
    from scipy.optimize import minimize

    prob = ScipyProblem(model, rest, gravity, r0, R0)
    tol_f, tol_m = model.options.force_tolerance_N, model.options.moment_tolerance_Nm

    def converged(intermediate_result):
        # Stop at exactly wristctl's criterion, so both solvers do the same job.
        res_f, res_m = residuals(prob._state(intermediate_result.x)[0].gradient)
        if res_f <= tol_f and res_m <= tol_m:
            raise StopIteration

    x0 = np.zeros(12)
    if max(residuals(prob._state(x0)[0].gradient)) <= min(tol_f, tol_m):
        return r0, R0, 0, residuals(prob._state(x0)[0].gradient)
    res = minimize(prob.fun, x0, jac=prob.jac, hess=prob.hess, method=method,
                   callback=converged, options={"gtol": 1e-14, "maxiter": 1000})
    r, R = prob.final(res.x)
    ev = evaluate(model.geometry, r, R, rest, gravity, prob.zero, prob.zero)
    return r, R, int(res.nit), residuals(ev.gradient)


class _Converged(Exception):
    """Raised from MuJoCo's residual callback at the first point meeting the criterion."""

    def __init__(self, x: np.ndarray) -> None:
        super().__init__()
        self.x = x


def solve_mujoco(model, rest, gravity, r0, R0):
    """The same equilibrium by MuJoCo's least squares on the stationarity residual."""
    from mujoco import minimize

    prob = ScipyProblem(model, rest, gravity, r0, R0)
    tol_f, tol_m = model.options.force_tolerance_N, model.options.moment_tolerance_Nm
    calls = 0

    def residual(x):
        nonlocal calls
        x = np.asarray(x)
        if x.ndim == 2 and x.shape[1] > 1:  # a batch (finite differences: not used here)
            return np.stack([residual(x[:, k]) for k in range(x.shape[1])], axis=1)
        x = x.ravel()
        calls += 1
        res_f, res_m = residuals(prob._state(x)[0].gradient)
        if res_f <= tol_f and res_m <= tol_m:  # wristctl's criterion, as for scipy
            raise _Converged(x.copy())
        return prob.jac(x).reshape(-1, 1)

    def jacobian(x, _r):
        return prob.hess(np.asarray(x).ravel())

    x0 = np.zeros(12)
    try:
        x, _trace = minimize.least_squares(x0, residual, jacobian=jacobian, verbose=0,
                                           max_iter=200, mu_max=1e14)
    except _Converged as done:
        x = done.x
    r, R = prob.final(np.asarray(x).ravel())
    ev = evaluate(model.geometry, r, R, rest, gravity, prob.zero, prob.zero)
    return r, R, calls, residuals(ev.gradient)


def have_mujoco() -> bool:
    try:
        from mujoco import minimize  # noqa: F401
    except ImportError:
        return False
    return True


def time_calls(fn, repeat: int) -> tuple[np.ndarray, object]:
    out = fn()
    ts = np.empty(repeat)
    for i in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        ts[i] = time.perf_counter() - t0
    return ts, out


def angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1000, help="timed calls per case (kernel)")
    ap.add_argument("--numpy-repeat", type=int, default=60,
                    help="timed calls per case (numpy reference path)")
    ap.add_argument("--scipy-repeat", type=int, default=15, help="timed calls per case (scipy)")
    ap.add_argument("--mujoco-repeat", type=int, default=10,
                    help="timed calls per case (MuJoCo least_squares)")
    ap.add_argument("--method", default="trust-exact", choices=["trust-exact", "trust-krylov"])
    ap.add_argument("--wrist", default=None,
                    help="wrist configuration file (default: the built-in wrist.yaml)")
    ap.add_argument("--out", default="bench-results/statics.json", help="JSON output file")
    args = ap.parse_args(argv)

    model = WristModel.from_config(args.wrist)
    kernel_name = backend_name()
    mujoco = have_mujoco()
    if not mujoco:
        print("mujoco is not installed (pip install -e '.[bench]'): the MuJoCo column is "
              "skipped")
    saved = os.environ.get(ENV_VAR)
    os.environ[ENV_VAR] = "numpy"
    try:
        reference = WristModel.from_config(args.wrist)
    finally:
        if saved is None:
            del os.environ[ENV_VAR]
        else:
            os.environ[ENV_VAR] = saved
    geom = model.geometry
    bodies = model.config.free_bodies  # the assembly pose: the solver's cold start
    r_asm = np.array([b.assembly_position_m for b in bodies])
    R_asm = np.array([matrix_from_quaternion(b.assembly_quaternion_wxyz) for b in bodies])
    rows = []
    for name, (u, g) in CASES.items():
        near = model.equilibrium(u + WARM_OFFSET, gravity=g)
        near_np = reference.equilibrium(u + WARM_OFFSET, gravity=g)
        rest = geom.rest_length.copy()
        rest[geom.tendons] = u
        t_cold, cold = time_calls(lambda u=u, g=g: model.equilibrium(u, gravity=g), args.repeat)
        t_warm, warm = time_calls(
            lambda u=u, g=g, near=near: model.equilibrium(u, gravity=g, start=near), args.repeat
        )
        tn_cold, cold_np = time_calls(lambda u=u, g=g: reference.equilibrium(u, gravity=g),
                                      args.numpy_repeat)
        tn_warm, _ = time_calls(
            lambda u=u, g=g, near=near_np: reference.equilibrium(u, gravity=g, start=near),
            args.numpy_repeat,
        )
        ts_cold, (r_s, R_s, nit_cold, res_s) = time_calls(
            lambda rest=rest, g=g: solve_scipy(model, rest, g, r_asm, R_asm, args.method),
            args.scipy_repeat,
        )
        ts_warm, (_, _, nit_warm, res_sw) = time_calls(
            lambda rest=rest, g=g, near=near: solve_scipy(
                model, rest, g, near.positions, near.rotations, args.method),
            args.scipy_repeat,
        )
        if mujoco:
            tm_cold, (r_m, _, nit_m, res_m) = time_calls(
                lambda rest=rest, g=g: solve_mujoco(model, rest, g, r_asm, R_asm),
                args.mujoco_repeat)
            tm_warm, (_, _, nit_mw, res_mw) = time_calls(
                lambda rest=rest, g=g, near=near: solve_mujoco(
                    model, rest, g, near.positions, near.rotations), args.mujoco_repeat)
        p = geom.palm
        med_ms = lambda t: 1e3 * float(np.median(t))  # noqa: E731
        rows.append({
            "case": name,
            "kernel_cold_median_ms": med_ms(t_cold),
            "kernel_cold_p95_ms": 1e3 * float(np.percentile(t_cold, 95)),
            "kernel_warm_median_ms": med_ms(t_warm),
            "kernel_warm_p95_ms": 1e3 * float(np.percentile(t_warm, 95)),
            "numpy_cold_median_ms": med_ms(tn_cold),
            "numpy_warm_median_ms": med_ms(tn_warm),
            "iterations_cold": cold.iterations,
            "iterations_warm": warm.iterations,
            "numpy_iterations_cold": cold_np.iterations,
            "residual_force_N": cold.residual_force_N,
            "residual_moment_Nm": cold.residual_moment_Nm,
            "kernel_vs_numpy_palm_m": float(np.abs(cold.positions - cold_np.positions).max()),
            "scipy_cold_median_ms": med_ms(ts_cold),
            "scipy_warm_median_ms": med_ms(ts_warm),
            "scipy_iterations_cold": nit_cold,
            "scipy_iterations_warm": nit_warm,
            "scipy_residual_force_N": res_s[0],
            "scipy_warm_residual_force_N": res_sw[0],
            "agreement_palm_m": float(np.linalg.norm(cold.positions[p] - r_s[p])),
            "agreement_palm_deg": angle_deg(cold.rotations[p], R_s[p]),
            "numpy_over_kernel_cold": float(np.median(tn_cold) / np.median(t_cold)),
            "numpy_over_kernel_warm": float(np.median(tn_warm) / np.median(t_warm)),
            "scipy_over_kernel_cold": float(np.median(ts_cold) / np.median(t_cold)),
            "scipy_over_kernel_warm": float(np.median(ts_warm) / np.median(t_warm)),
        })
        if mujoco:
            rows[-1].update({
                "mujoco_cold_median_ms": med_ms(tm_cold),
                "mujoco_warm_median_ms": med_ms(tm_warm),
                "mujoco_iterations_cold": nit_m, "mujoco_iterations_warm": nit_mw,
                "mujoco_residual_force_N": res_m[0], "mujoco_warm_residual_force_N": res_mw[0],
                "mujoco_agreement_palm_m": float(np.linalg.norm(cold.positions[p] - r_m[p])),
                "mujoco_over_kernel_cold": float(np.median(tm_cold) / np.median(t_cold)),
                "mujoco_over_kernel_warm": float(np.median(tm_warm) / np.median(t_warm)),
            })

    hdr = (f"{'case':19s} {'kernel cold µs':>14s} {'warm µs':>8s} {'it c/w':>6s} | "
           f"{'numpy cold µs':>13s} {'warm µs':>8s} | {'scipy cold µs':>13s} {'warm µs':>8s} | "
           f"{'np/k cold':>9s} {'warm':>6s} {'sp/k cold':>9s} {'warm':>6s} {'Δ np m':>8s}"
           + (f" | {'mujoco cold µs':>14s} {'warm µs':>8s} {'mj/k cold':>9s} {'warm':>6s}"
              if mujoco else ""))
    print(f"statics benchmark ({args.wrist or 'built-in wrist.yaml'}): kernel = {kernel_name}, "
          f"numpy reference, scipy {args.method}"
          + (", MuJoCo least_squares" if mujoco else "")
          + f"; medians of {args.repeat} / {args.numpy_repeat} / {args.scipy_repeat}"
          + (f" / {args.mujoco_repeat}" if mujoco else "") + " calls")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(f"{r['case']:19s} {1e3 * r['kernel_cold_median_ms']:14.1f} "
              f"{1e3 * r['kernel_warm_median_ms']:8.1f} "
              f"{r['iterations_cold']:>3d}/{r['iterations_warm']:<2d} | "
              f"{1e3 * r['numpy_cold_median_ms']:13.1f} {1e3 * r['numpy_warm_median_ms']:8.1f} | "
              f"{1e3 * r['scipy_cold_median_ms']:13.1f} {1e3 * r['scipy_warm_median_ms']:8.1f} | "
              f"{r['numpy_over_kernel_cold']:9.1f} {r['numpy_over_kernel_warm']:6.1f} "
              f"{r['scipy_over_kernel_cold']:9.1f} {r['scipy_over_kernel_warm']:6.1f} "
              f"{r['kernel_vs_numpy_palm_m']:8.1e}"
              + (f" | {1e3 * r['mujoco_cold_median_ms']:14.1f} "
                 f"{1e3 * r['mujoco_warm_median_ms']:8.1f} "
                 f"{r['mujoco_over_kernel_cold']:9.1f} {r['mujoco_over_kernel_warm']:6.1f}"
                 if mujoco else ""))
    med = lambda k: float(np.median([r[k] for r in rows]))  # noqa: E731
    summary = {
        "kernel": kernel_name,
        "warm_median_us": 1e3 * med("kernel_warm_median_ms"),
        "cold_median_us": 1e3 * med("kernel_cold_median_ms"),
        "numpy_warm_median_us": 1e3 * med("numpy_warm_median_ms"),
        "numpy_cold_median_us": 1e3 * med("numpy_cold_median_ms"),
        "numpy_over_kernel_warm": med("numpy_over_kernel_warm"),
        "numpy_over_kernel_cold": med("numpy_over_kernel_cold"),
        "scipy_over_kernel_warm": med("scipy_over_kernel_warm"),
        "scipy_over_kernel_cold": med("scipy_over_kernel_cold"),
        "mujoco_over_kernel_warm": med("mujoco_over_kernel_warm") if mujoco else None,
        "mujoco_over_kernel_cold": med("mujoco_over_kernel_cold") if mujoco else None,
        "wrist": args.wrist or "built-in",
        "load_average": list(os.getloadavg()),
        "targets": {"warm_median_us": 30.0, "numpy_over_kernel_warm": 30.0,
                    "cold_median_us": 150.0},
    }
    print(f"\nmedian over cases: kernel warm {summary['warm_median_us']:.1f} µs (target ≤ 30), "
          f"cold {summary['cold_median_us']:.1f} µs (target ≤ 150); numpy path / kernel "
          f"warm {summary['numpy_over_kernel_warm']:.1f}x (target ≥ 30x), cold "
          f"{summary['numpy_over_kernel_cold']:.1f}x; scipy / kernel cold "
          f"{summary['scipy_over_kernel_cold']:.1f}x / warm "
          f"{summary['scipy_over_kernel_warm']:.1f}x; "
          + (f"MuJoCo / kernel cold {summary['mujoco_over_kernel_cold']:.1f}x / warm "
             f"{summary['mujoco_over_kernel_warm']:.1f}x; " if mujoco else "")
          + "load average "
          f"{' '.join(f'{x:.2f}' for x in summary['load_average'])}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({
        "machine": {"python": sys.version.split()[0], "numpy": np.__version__,
                    "platform": platform.platform(), "processor": platform.processor()},
        "method": args.method, "rows": rows, "summary": summary,
    }, indent=2))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
