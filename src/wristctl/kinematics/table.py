"""The ``table`` inverse: the exact solution tabulated over the workspace, interpolated.

The grid is regular in the tilt ``(rx, ry)`` [rad]; the third axis is the position
``u ∈ [0, 1]`` between the softest and the stiffest state that satisfies every tendon
constraint at that tilt (exact :meth:`ExactSolver.stiffness_range`, no motor
limits).  Normalising the screw travel this way puts the steep rise of the stiffness
near the remaining-length limit at the same ``u`` in every column, so bilinear
interpolation in the tilt stays accurate.  Every node stores the exact
``(θ1, θ2, d3, log K)``.  A query blends the four surrounding columns into a profile
along ``u``, applies the motor limits (so one table serves any motor limits), and
inverts ``log K`` on the monotone cubic (PCHIP) through the profile's nodes, taking the
motors from the same kind of cubic — no statics solve.

The table is cached on disk (``.npz``) under ``$WRISTCTL_CACHE_DIR`` or
``~/.cache/wristctl``, named by a SHA-256 of the configuration's content
(``config.raw``, canonical JSON), the gravity and the resolution, and rebuilt when any
of them changes.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristctl.disk_cache import cache_dir
from wristctl.errors import UnreachableTarget
from wristctl.kinematics.actuation import ActuationMap
from wristctl.kinematics.constraints import Constraint, ConstraintName, Limits, motor_range
from wristctl.kinematics.exact import ExactSolver, NoSolution, RangeSearch
from wristctl.kinematics.targets import StiffnessTarget
from wristctl.progress import ProgressLine
from wristctl.statics.model import WristModel

FloatArray = NDArray[np.float64]

TABLE_FORMAT_VERSION = 2
"""Bumped whenever the table layout or its construction changes (invalidates caches)."""

# Fields stored per node.
_TH1, _TH2, _D3, _LOGK = range(4)
_N_FIELDS = 4
_U_EXPONENT = 1.5  # u nodes crowd towards u = 1, where log K rises steeply
_RANGE_SAMPLES = 9  # screw samples of each column's stiffness range search


@dataclass(frozen=True)
class TableResolution:
    """Grid size of the table.

    Attributes
    ----------
    n_tilt : int
        Nodes along each of rx and ry (≥ 3).
    n_d3 : int
        Nodes along the normalised screw axis ``u`` (≥ 3).
    """

    n_tilt: int = 33
    n_d3: int = 25

    def __post_init__(self) -> None:
        if self.n_tilt < 3 or self.n_d3 < 3:
            raise ValueError(f"table resolution must be at least 3 x 3, got {self}")

    @property
    def nodes(self) -> int:
        """Total number of grid nodes."""
        return self.n_tilt * self.n_tilt * self.n_d3


def _cache_problem(folder: Path) -> str | None:
    """Why ``folder`` cannot take the cache (created if missing), or None if it can."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=".probe-", dir=folder)
        os.close(fd)
        os.unlink(name)
    except OSError as exc:
        return str(exc.strerror or exc)
    return None


def config_hash(model: WristModel, resolution: TableResolution,
                gravity: FloatArray, tilt_limit_rad: float | None,
                limits: Limits | None = None) -> str:
    """SHA-256 over the configuration content, gravity, resolution and format version.

    The motor limits enter only through the default tilt extent of the grid, so they
    are hashed only when ``tilt_limit_rad`` is None.  Gravity and the tilt limit may be
    computed (a scene's mount rotates gravity through ``cos``/``sin``, whose last bits
    differ between CPUs and libms), so they enter as whole multiples of a fine
    resolution (:func:`_key_quantum`: 1e-9 m/s², 1e-12 rad), far finer than any change
    that moves the table: a last-bit difference does not give another machine another
    key (a near-zero component included, which a relative rounding would not absorb).
    """
    doc = {
        "motor_limits": None if (limits is None or tilt_limit_rad is not None)
        else limits.to_json()["motors"],
        "config": model.config.raw,
        "gravity_nm_s2": [_key_quantum(g, 1e-9) for g in gravity],
        "resolution": [resolution.n_tilt, resolution.n_d3],
        "tilt_limit_rad": None if tilt_limit_rad is None
        else _key_quantum(tilt_limit_rad, 1e-12),
        "version": TABLE_FORMAT_VERSION,
    }
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


def _key_quantum(x: float, resolution: float) -> int:
    """A computed float as a cache-key token: the nearest whole multiple of
    ``resolution`` (in the value's unit)."""
    return round(float(x) / resolution)


def _stderr_progress() -> Callable[[int, int, float], None]:
    """Table-build progress on stderr (a :class:`~wristctl.progress.ProgressLine`)."""
    line = ProgressLine()
    grid_start_s = 0.0

    def report(done: int, total: int, elapsed_s: float) -> None:
        nonlocal grid_start_s
        if not done:
            grid_start_s = elapsed_s
            line.update(f"building IK table: sizing the tilt grid, {elapsed_s:5.1f} s elapsed")
            return
        left = (elapsed_s - grid_start_s) / done * (total - done)
        line.update(f"building IK table: {done}/{total} grid points ({100 * done / total:3.0f} "
                    f"%), {elapsed_s:5.1f} s elapsed, ~{left:5.1f} s left")
        if done == total:
            line.close()

    return report


# What bounds a column, by its code in ``binding`` (the order is part of the cache format).
_BINDINGS = (Constraint.REMAINING_LENGTH, Constraint.TENSION_MIN, Constraint.TENSION_MAX,
             Constraint.STABILITY, Constraint.TILT, Constraint.CONTACT)


class KinematicsTable:
    """The tabulated inverse.  Build with :meth:`load_or_build`.

    Attributes
    ----------
    tilt_axis : ndarray, shape (n_tilt,)
        Node values of rx and of ry [rad].
    u_axis : ndarray, shape (n_u,)
        Node values of the normalised screw axis, 0 (softest) … 1 (stiffest).
    data : ndarray, shape (n_tilt, n_tilt, n_u, 4)
        Per node ``θ1 [rad], θ2 [rad], d3 [m], log K [ln(N/m)]``.
    valid : ndarray of bool, shape (n_tilt, n_tilt)
        Columns whose tilt is reachable at some stiffness.
    binding : ndarray of int, shape (n_tilt, n_tilt, 2)
        Index into the constraint names of what bounds each column below and above.
    key : str
        The SHA-256 the cache file is named by.
    build_time_s : float
        Wall time of the build [s].
    """

    def __init__(self, tilt_axis: FloatArray, u_axis: FloatArray, data: FloatArray,
                 valid: NDArray[np.bool_], binding: NDArray[np.int64], key: str,
                 build_time_s: float) -> None:
        self.tilt_axis = tilt_axis
        self.u_axis = u_axis
        self.data = data
        self.valid = valid
        self.binding = binding
        self.key = key
        self.build_time_s = build_time_s
        self.last_reason = ""
        n = tilt_axis.size
        self._t0 = float(tilt_axis[0])
        self._h = float(tilt_axis[1] - tilt_axis[0])
        self._n = n
        self._nu = u_axis.size
        # Field-major rows, so that one bilinear blend yields all four profiles.
        self._flat = np.ascontiguousarray(
            np.moveaxis(data, 3, 2).reshape(n, n, _N_FIELDS * self._nu)
        )
        self._valid = valid.tolist()

    # -- construction ----------------------------------------------------------
    @classmethod
    def load_or_build(
        cls,
        model: WristModel,
        actuation: ActuationMap,
        *,
        resolution: TableResolution | None = None,
        gravity: ArrayLike | None = None,
        directory: str | Path | None = None,
        tilt_limit_rad: float | None = None,
        limits: Limits | None = None,
        progress: bool | Callable[[int, int, float], None] = True,
    ) -> KinematicsTable:
        """The cached table for this configuration, built (and saved) when missing.

        Parameters
        ----------
        resolution : TableResolution, optional
        gravity : array_like, shape (3,), optional
            [m/s²]; the configuration's when None.
        directory : str or Path, optional
            Cache folder; :func:`cache_dir` when None.
        tilt_limit_rad : float, optional
            Half-width of the tilt grid [rad]; when None, the workspace's extent under
            ``limits`` (motor ranges included), at most 45°.
        limits : Limits, optional
            Used only to size the grid; the table stores the tendon-feasible range and
            applies motor limits at query time.
        progress : bool or callable
            Print progress to stderr (True), stay quiet (False), or call
            ``progress(done_points, total_points, elapsed_s)`` (``done_points`` is 0
            while the tilt grid is sized); the build is silent for at most one grid
            point or one direction of that sizing.
        """
        res = resolution or TableResolution()
        g = model.default_gravity if gravity is None else np.asarray(gravity, dtype=float)
        key = config_hash(model, res, g, tilt_limit_rad, limits)
        folder = cache_dir() if directory is None else Path(directory)
        path = folder / f"ik-table-{key[:20]}.npz"
        if path.is_file():
            try:
                with np.load(path, allow_pickle=False) as z:
                    if str(z["key"]) == key:
                        return cls(z["tilt_axis"], z["u_axis"], z["data"], z["valid"],
                                   z["binding"], key, float(z["build_time_s"]))
            except (OSError, KeyError, ValueError):
                pass  # unreadable or foreign file: rebuild and overwrite it
        unwritable = _cache_problem(folder)
        if unwritable is not None:  # say so before the build, not after it
            print(f"wristctl: the kinematics table cannot be cached in {folder} ({unwritable}); "
                  "it is built for this run only (set WRISTCTL_CACHE_DIR to a writable "
                  "folder)", file=sys.stderr, flush=True)
        elif progress is True:
            ProgressLine().note(
                f"building the IK table ({res.n_tilt} x {res.n_tilt} x {res.n_d3}) for this "
                f"configuration, once: it is cached as {path} (WRISTCTL_CACHE_DIR)")
        table = cls.build(model, actuation, resolution=res, gravity=g,
                          tilt_limit_rad=tilt_limit_rad, limits=limits, progress=progress,
                          key=key)
        if unwritable is None:
            tmp = path.with_name(path.name + f".{os.getpid()}.tmp.npz")
            try:
                np.savez(tmp, tilt_axis=table.tilt_axis, u_axis=table.u_axis,
                         data=table.data, valid=table.valid, binding=table.binding,
                         key=np.array(key), build_time_s=np.array(table.build_time_s))
                os.replace(tmp, path)
            except OSError as exc:  # the table is good; only the cache is lost
                print(f"wristctl: could not cache the kinematics table as {path} "
                      f"({exc.strerror or exc}); it is built again next time",
                      file=sys.stderr, flush=True)
        return table

    @classmethod
    def build(
        cls,
        model: WristModel,
        actuation: ActuationMap,
        *,
        resolution: TableResolution,
        gravity: FloatArray,
        tilt_limit_rad: float | None = None,
        limits: Limits | None = None,
        progress: bool | Callable[[int, int, float], None] = True,
        key: str = "",
    ) -> KinematicsTable:
        """Tabulate the exact solution (no cache).  See :meth:`load_or_build`."""
        t_start = time.perf_counter()
        report = _stderr_progress() if progress is True else (progress or None)
        n, nu = resolution.n_tilt, resolution.n_d3

        def tick(done: int) -> None:
            if report:
                report(done, n * n, time.perf_counter() - t_start)

        free = Limits.from_config(model.config, actuation.motor_names)
        solver = ExactSolver(model, actuation, free, gravity=gravity)
        if tilt_limit_rad is not None:
            R = float(tilt_limit_rad)
        else:
            R = _tilt_extent(ExactSolver(model, actuation, limits or free, gravity=gravity),
                             DEFAULT_TILT_CAP_RAD, tick=lambda: tick(0))
            tick(0)
        tilt_axis = np.linspace(-R, R, n)
        u_axis = 1.0 - (1.0 - np.linspace(0.0, 1.0, nu)) ** _U_EXPONENT
        data = np.zeros((n, n, nu, _N_FIELDS))
        valid = np.zeros((n, n), dtype=bool)
        binding = np.full((n, n, 2), _BINDINGS.index(Constraint.TILT), dtype=np.int64)
        warm: RangeSearch | None = None  # the last reachable column's search
        trend: RangeSearch | None = None  # the one before it, when on the same row
        for a in range(n):
            order = range(n) if a % 2 == 0 else range(n - 1, -1, -1)  # serpentine
            last = (-1, -1)  # grid index of ``warm``
            for done, b in enumerate(order, start=a * n):
                if done:
                    tick(done)
                tilt = np.array([tilt_axis[a], tilt_axis[b]])
                # Each screw sample starts from the same sample of the neighbouring
                # column (a short continuation in tilt), each bound's search from the
                # bound there, extrapolated along the row; each node from the one
                # below it, the first from the softest state itself.
                found = solver.search_range(
                    tilt, samples=_RANGE_SAMPLES, warm=warm,
                    trend=trend if last[0] == a and abs(last[1] - b) == 1 else None,
                    recheck_empty=False)
                rng = found.range
                if rng.empty:
                    trend = None
                    continue
                trend = warm if last[0] == a and abs(last[1] - b) == 1 else None
                warm, last = found, (a, b)
                binding[a, b] = [_code(rng.binding_min), _code(rng.binding_max)]
                st, top = found.low, found.high
                assert st is not None and top is not None
                column = np.empty((nu, _N_FIELDS))
                column[0] = (*st.motors, st.log_k)
                # The end nodes are the bounds' own states: where a closing contact
                # sets the upper bound, the stiffness jumps as the contact loads, and a
                # fresh solve at the same screw position could land on either side.
                column[-1] = (*top.motors, top.log_k)
                try:
                    for k in range(1, nu - 1):
                        d3 = rng.d3_min_m + float(u_axis[k]) * (rng.d3_max_m - rng.d3_min_m)
                        st = solver.solve_tilt(tilt, d3, st)
                        column[k] = (*st.motors, st.log_k)
                except NoSolution:
                    continue
                data[a, b], valid[a, b] = column, True
        tick(n * n)
        return cls(tilt_axis, u_axis, data, valid, binding, key, time.perf_counter() - t_start)

    # -- queries -----------------------------------------------------------------
    def _profile(self, tilt: FloatArray) -> tuple[FloatArray, ...] | None:
        """``(θ1, θ2, d3, log K)`` along ``u`` at ``tilt``; None outside the workspace."""
        fa = (tilt[0] - self._t0) / self._h
        fb = (tilt[1] - self._t0) / self._h
        n = self._n
        if not (0.0 <= fa <= n - 1 and 0.0 <= fb <= n - 1):
            return None
        a = min(int(fa), n - 2)
        b = min(int(fb), n - 2)
        x, y = fa - a, fb - b
        w00, w01, w10, w11 = (1 - x) * (1 - y), (1 - x) * y, x * (1 - y), x * y
        v0, v1 = self._valid[a], self._valid[a + 1]
        if ((w00 > 0 and not v0[b]) or (w01 > 0 and not v0[b + 1])
                or (w10 > 0 and not v1[b]) or (w11 > 0 and not v1[b + 1])):
            return None
        f = self._flat
        p = w00 * f[a, b] + w01 * f[a, b + 1] + w10 * f[a + 1, b] + w11 * f[a + 1, b + 1]
        return tuple(p.reshape(_N_FIELDS, self._nu))

    def _reason(self, tilt: FloatArray, side: int) -> Constraint:
        """The binding constraint of the column nearest ``tilt`` (side 0 low, 1 high)."""
        i = int(np.clip(round((tilt[0] - self._t0) / self._h), 0, self._n - 1))
        j = int(np.clip(round((tilt[1] - self._t0) / self._h), 0, self._n - 1))
        return _BINDINGS[int(self.binding[i, j, side])]

    def interval(self, tilt: FloatArray, limits: Limits, screw: int = 2
                 ) -> tuple[float, float, tuple[FloatArray, ...], ConstraintName | None,
                            ConstraintName | None] | None:
        """Feasible ``u`` interval at ``tilt``: ``(u_lo, u_hi, profile, why_lo, why_hi)``.

        ``why_lo`` / ``why_hi`` name the motor range that cuts the interval, None
        where the column's own (tendon) bound holds (:meth:`_reason`).  None when the
        tilt is outside the workspace, or the motor limits exclude every state
        (:attr:`last_reason` says why).
        """
        prof = self._profile(tilt)
        if prof is None:
            self.last_reason = f"{Constraint.TILT} (outside the workspace)"
            return None
        u = self.u_axis
        why_lo: ConstraintName | None = None
        why_hi: ConstraintName | None = None
        if not limits.has_motor_limits:
            return 0.0, 1.0, prof, why_lo, why_hi
        caps = [i for i in range(3) if i != screw]
        lo, hi = limits.motor_lower, limits.motor_upper
        parts, names = [], []
        for col, m in zip(prof[:3], (caps[0], caps[1], screw), strict=True):
            scale = 1e-3 if m == screw else 0.1
            parts.append((col - lo[m]) / scale)
            parts.append((hi[m] - col) / scale)
            names.extend([motor_range(limits.motor_names[m])] * 2)
        P = np.stack(parts)
        g = P.min(axis=0)
        idx = np.flatnonzero(g >= 0.0)
        if idx.size == 0:
            self.last_reason = names[int(np.argmin(P[:, int(np.argmax(g))]))]
            return None
        i0 = int(idx[0])
        breaks = np.flatnonzero(np.diff(idx) > 1)
        i1 = int(idx[breaks[0]]) if breaks.size else int(idx[-1])
        u_lo, u_hi = float(u[i0]), float(u[i1])
        if i0 > 0:
            t = g[i0] / (g[i0] - g[i0 - 1])
            u_lo = float(u[i0] - t * (u[i0] - u[i0 - 1]))
            why_lo = names[int(np.argmin(P[:, i0 - 1]))]
        if i1 < u.size - 1:
            t = g[i1] / (g[i1] - g[i1 + 1])
            u_hi = float(u[i1] + t * (u[i1 + 1] - u[i1]))
            why_hi = names[int(np.argmin(P[:, i1 + 1]))]
        return u_lo, u_hi, prof, why_lo, why_hi

    def motors(self, tilt: ArrayLike, stiffness: StiffnessTarget, limits: Limits,
               screw: int = 2) -> tuple[FloatArray, float]:
        """Motor positions ``(θ1, θ2, d3)`` and the target stiffness [N/m] for a tilt.

        Raises
        ------
        UnreachableTarget
            By the table; ``nearest`` is a dict with ``tilt_rad`` and
            ``radial_stiffness_N_per_m``.
        """
        t = tilt if isinstance(tilt, np.ndarray) else np.asarray(tilt, dtype=float)
        iv = self.interval(t, limits, screw)
        if iv is None:
            raise self._unreachable_tilt(t, stiffness, limits, screw, self.last_reason)
        u_lo, u_hi, (th1, th2, d3, lk), why_lo, why_hi = iv
        u = self.u_axis
        if u_lo == 0.0 and u_hi == 1.0:
            lk_lo, lk_hi = float(lk[0]), float(lk[-1])
        else:
            lk_lo, lk_hi = float(np.interp(u_lo, u, lk)), float(np.interp(u_hi, u, lk))
        k = stiffness.resolve(math.exp(lk_lo), math.exp(lk_hi))
        target = math.log(k)
        if target < lk_lo - 1e-12 or target > lk_hi + 1e-12:
            near = math.exp(min(max(target, lk_lo), lk_hi))
            low = target < lk_lo
            raise UnreachableTarget(
                (why_lo if low else why_hi) or self._reason(t, 0 if low else 1),
                f"radial stiffness {k:.6g} N/m is outside [{math.exp(lk_lo):.6g}, "
                f"{math.exp(lk_hi):.6g}] N/m reachable at tilt "
                f"{np.degrees(t).round(4).tolist()} deg (table); nearest reachable: "
                f"{near:.6g} N/m",
                {"tilt_rad": t.tolist(), "radial_stiffness_N_per_m": near},
            )
        m = self._along_u(lk, np.stack((th1, th2, d3)), target, u_lo, u_hi)
        if screw != 2:
            caps = [j for j in range(3) if j != screw]
            out = np.empty(3)
            out[caps[0]], out[caps[1]], out[screw] = m
            m = out
        return m, k

    def _along_u(self, lk: FloatArray, motors: FloatArray, target: float, u_lo: float,
                 u_hi: float) -> FloatArray:
        """The motors ``(θ1, θ2, d3)`` where the column's log K profile reaches
        ``target`` within ``[u_lo, u_hi]``: the shape-preserving cubic (PCHIP) along
        ``u`` (the tilt blend is bilinear).

        Parameters
        ----------
        lk : ndarray, shape (n_u,)
            log K [ln(N/m)] along :attr:`u_axis` at this tilt.
        motors : ndarray, shape (3, n_u)
            θ1 [rad], θ2 [rad], d3 [m] along :attr:`u_axis`.
        target : float
            log K to reach.
        u_lo, u_hi : float
            The feasible window of ``u``.
        """
        _, m = pchip_inverse(self.u_axis, lk, motors, target, u_lo, u_hi)
        return m

    def stiffness_range(self, tilt: ArrayLike, limits: Limits, screw: int = 2
                        ) -> tuple[float, float, ConstraintName, ConstraintName] | None:
        """``(K_min, K_max, binding_min, binding_max)`` [N/m] at ``tilt``; None if empty."""
        iv = self.interval(np.asarray(tilt, dtype=float), limits, screw)
        if iv is None:
            return None
        u_lo, u_hi, prof, why_lo, why_hi = iv
        t = np.asarray(tilt, dtype=float)
        lk = prof[3]
        return (math.exp(float(np.interp(u_lo, self.u_axis, lk))),
                math.exp(float(np.interp(u_hi, self.u_axis, lk))),
                why_lo or self._reason(t, 0), why_hi or self._reason(t, 1))

    def _unreachable_tilt(self, tilt: FloatArray, stiffness: StiffnessTarget, limits: Limits,
                          screw: int, reason: str) -> UnreachableTarget:
        """The error for a tilt with no feasible state, with the nearest reachable target."""
        rng0 = self.stiffness_range(np.zeros(2), limits, screw)
        if rng0 is None:
            return UnreachableTarget(reason, "no state satisfies every constraint even at "
                                     "zero tilt (table)", None)
        k0 = min(max(stiffness.resolve(rng0[0], rng0[1]), rng0[0]), rng0[1])
        lo_s, hi_s = 0.0, 1.0
        for _ in range(40):
            s = 0.5 * (lo_s + hi_s)
            r = self.stiffness_range(s * tilt, limits, screw)
            if r is not None and r[0] <= k0 <= r[1]:
                lo_s = s
            else:
                hi_s = s
        return UnreachableTarget(
            reason,
            f"tilt {np.degrees(tilt).round(4).tolist()} deg is not reachable (table); "
            f"nearest reachable along the same direction at {k0:.6g} N/m: "
            f"{np.degrees(lo_s * tilt).round(4).tolist()} deg",
            {"tilt_rad": (lo_s * tilt).tolist(), "radial_stiffness_N_per_m": k0},
        )


def _pchip_slope(h0: float, h1: float, d0: float, d1: float) -> float:
    """Fritsch–Carlson slope at an interior node between secants ``d0`` (left, width
    ``h0``) and ``d1`` (right, width ``h1``): a weighted harmonic mean, 0 at extrema."""
    if d0 * d1 <= 0.0:
        return 0.0
    w1, w2 = 2.0 * h1 + h0, h1 + 2.0 * h0
    return (w1 + w2) / (w1 / d0 + w2 / d1)


def _pchip_end(h0: float, h1: float, d0: float, d1: float) -> float:
    """One-sided three-point slope at an end node (``d0`` the end secant), limited so
    that the cubic stays monotone (as scipy's PchipInterpolator)."""
    d = ((2.0 * h0 + h1) * d0 - h0 * d1) / (h0 + h1)
    if d * d0 <= 0.0:
        return 0.0
    if d0 * d1 < 0.0 and abs(d) > 3.0 * abs(d0):
        return 3.0 * d0
    return d


def _segment_slopes(h: list[float], y: list[float], off: int, first: bool, last: bool
                    ) -> tuple[float, float]:
    """Monotone-cubic slopes at the window's nodes ``off`` and ``off + 1``.

    ``h`` are the window's node spacings, ``y`` its values (nodes ``i − 1 … i + 2`` of
    the profile, clipped at its ends); ``first`` / ``last``: node ``off`` is the
    profile's first node / node ``off + 1`` its last.
    """
    d = [(y[k + 1] - y[k]) / h[k] for k in range(len(h))]
    if first:
        s0 = _pchip_end(h[0], h[1], d[0], d[1]) if len(h) > 1 else d[0]
    else:
        s0 = _pchip_slope(h[off - 1], h[off], d[off - 1], d[off])
    if last:
        s1 = _pchip_end(h[-1], h[-2], d[-1], d[-2]) if len(h) > 1 else d[-1]
    else:
        s1 = _pchip_slope(h[off], h[off + 1], d[off], d[off + 1])
    return s0, s1


def _hermite(t: float, h: float, y0: float, y1: float, s0: float, s1: float) -> float:
    t2 = t * t
    t3 = t2 * t
    return ((2 * t3 - 3 * t2 + 1) * y0 + (t3 - 2 * t2 + t) * h * s0
            + (-2 * t3 + 3 * t2) * y1 + (t3 - t2) * h * s1)


def pchip_inverse(u: FloatArray, lk: FloatArray, motors: FloatArray, target: float,
                   u_lo: float, u_hi: float) -> tuple[float, FloatArray]:
    """``u`` where the monotone cubic through ``lk`` reaches ``target``, and the motors
    there (each row of ``motors`` a monotone cubic over ``u`` too).

    ``log K`` rises steeply and with curvature towards the remaining-length limit;
    linear interpolation there cost up to 1.5 % in stiffness (``tools/bench_kinematics``).
    Scalar code: a query touches four nodes per profile, and numpy's per-call overhead
    would dominate.
    """
    n = u.size
    i = min(max(int(lk.searchsorted(target, side="right")) - 1, 0), n - 2)
    lo_k, hi_k = max(i - 1, 0), min(i + 3, n)
    x = u[lo_k:hi_k].tolist()
    hs = [x[k + 1] - x[k] for k in range(len(x) - 1)]
    first, last = i == 0, i + 1 == n - 1
    yk = lk[lo_k:hi_k].tolist()
    off = i - lo_k
    h = hs[off]
    y0, y1 = yk[off], yk[off + 1]
    s0, s1 = _segment_slopes(hs, yk, off, first, last)
    # Solve H(t) = target on [0, 1]: Newton from the linear guess, kept in a bracket.
    t = 0.5 if y1 == y0 else min(max((target - y0) / (y1 - y0), 0.0), 1.0)
    lo, hi = 0.0, 1.0
    for _ in range(12):
        r = _hermite(t, h, y0, y1, s0, s1) - target
        if abs(r) < 1e-11:  # in log K: a relative stiffness error of 1e-11
            break
        if r > 0.0:
            hi = t
        else:
            lo = t
        t2 = t * t
        dH = ((6 * t2 - 6 * t) * y0 + (3 * t2 - 4 * t + 1) * h * s0
              + (-6 * t2 + 6 * t) * y1 + (3 * t2 - 2 * t) * h * s1)
        step = t - r / dH if dH > 0.0 else 0.5 * (lo + hi)
        t = step if lo < step < hi else 0.5 * (lo + hi)
    us = min(max(x[off] + t * h, u_lo), u_hi)
    t = (us - x[off]) / h
    out = []
    for ym in motors[:, lo_k:hi_k].tolist():
        m0, m1 = _segment_slopes(hs, ym, off, first, last)
        out.append(_hermite(t, h, ym[off], ym[off + 1], m0, m1))
    return float(us), np.array(out)


def _code(name: ConstraintName) -> int:
    """``name``'s index in ``_BINDINGS``; a motor range (only with motor limits, which
    the build does not apply) counts as the tilt."""
    return _BINDINGS.index(name) if name in _BINDINGS else _BINDINGS.index(Constraint.TILT)


DEFAULT_TILT_CAP_RAD = math.radians(45.0)
"""Largest half-width of the tilt grid [rad] (the paper's ROM is about 33°)."""


def _tilt_extent(solver: ExactSolver, cap: float, directions: int = 8,
                 tick: Callable[[], None] | None = None) -> float:
    """Half-width [rad] of a square tilt grid covering the workspace up to ``cap``;
    ``tick()`` is called after each direction searched."""
    extent = 0.0
    for i in range(directions):
        if i and tick is not None:
            tick()
        a = 2.0 * math.pi * i / directions
        u = np.array([math.cos(a), math.sin(a)])
        if solver.reachable(cap * u, samples=_RANGE_SAMPLES):
            return cap
        lo, hi = 0.0, cap
        for _ in range(8):
            s = 0.5 * (lo + hi)
            if not solver.reachable(s * u, samples=_RANGE_SAMPLES):
                hi = s
            else:
                lo = s
        extent = max(extent, hi * max(abs(u[0]), abs(u[1])))
    return min(cap, 1.05 * extent)


__all__ = ["KinematicsTable", "TableResolution", "cache_dir", "config_hash"]
