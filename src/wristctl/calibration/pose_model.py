"""The calibration fit's model: predicted dwell poses as a function of the parameter
values, with the statics in the loop, and their Jacobian through the equilibrium.

For parameter values ``x`` the model predicts, for every dwell, the palm pose that
the measured motor positions produce (actuation map → rest lengths → equilibrium
under the recording's gravity and load); equilibria are warm-started from the
previous evaluation, and on the compiled kernel all dwells of a recording are solved
in one call.  The Jacobian costs no solve: ``dx*/dp = −H⁻¹ ∂g/∂p`` at each dwell's
equilibrium (implicit function theorem; :meth:`PoseModel.jacobian`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from wristctl.calibration.dwells import Dwells
from wristctl.calibration.identifiability import jacobian
from wristctl.calibration.parameters import Parameter, overlay_for
from wristctl.config._schema import Where, merge_overlay
from wristctl.config.wrist import WristConfig, mounted, parse_wrist_config
from wristctl.errors import CalibrationError, EquilibriumError
from wristctl.kinematics.actuation import ActuationMap
from wristctl.statics import EquilibriumResult, WristModel
from wristctl.statics.backend import KernelSolver
from wristctl.statics.energy import Geometry
from wristctl.statics.rotations import (
    quaternions_from_matrices,
    quaternions_multiply,
    rotation_vectors_from_quaternions,
)

if TYPE_CHECKING:
    from wristctl.calibration.fit import FitOptions

FloatArray = NDArray[np.float64]

#: Central-difference step of the model arrays in a parameter (scaled coordinates);
#: the arrays are linear in every parameter but the palm mass under a hung load.
_SENSITIVITY_STEP = 1e-3


def _conjugate(q: FloatArray) -> FloatArray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


# ------------------------------------------------------------------ model arrays
@dataclass
class _Arrays:
    """One parameter vector's model arrays (what :class:`_Patch` produces).

    ``mass`` and ``com`` are per body name, before any hung load is folded in.
    """

    stiffness: FloatArray
    rest_length: FloatArray
    end_local: FloatArray
    mass: dict[str, float]
    com: dict[str, tuple[float, ...]]
    actuation: ActuationMap


class _Patch:
    """A parameter overlay applied to the parsed configuration's model arrays.

    The overlay (:func:`~wristctl.calibration.parameters.overlay_for`, the one mapping
    from a parameter to the configuration) is read as parsing the overlaid
    configuration would read it — element stiffness and rest length, node positions,
    body mass and centre of mass, motor gains and zero offsets — but straight into
    the arrays the statics and the actuation map are built from, without merging,
    re-parsing and re-validating the whole document for every evaluation.
    :meth:`apply` returns None for an overlay that sets anything else or a value the
    parser would refuse; the caller then parses (and so reports the error as before).
    ``tests/test_calibration_fit.py`` holds both routes to the same arrays.
    """

    def __init__(self, base: WristConfig) -> None:
        self.base = base
        els = base.elements
        self.element = {e.name: i for i, e in enumerate(els)}
        self.is_tendon = [e.kind == "tendon" for e in els]
        self.stiffness = np.array([e.stiffness_N_per_m for e in els])
        self.rest_length = np.array([e.rest_length_m for e in els])
        self.tendons = np.array([i for i, e in enumerate(els) if e.kind == "tendon"],
                                dtype=np.intp)
        node_by_name = {n.name: n for n in base.nodes}
        E = len(els)
        self.ends_of: dict[str, list[int]] = {n: [] for n in node_by_name}
        self.end_local = np.empty((2 * E, 3))
        for side in (0, 1):
            for e, el in enumerate(els):
                self.ends_of[el.nodes[side]].append(side * E + e)
                self.end_local[side * E + e] = node_by_name[el.nodes[side]].position_m
        self.mass = {b.name: b.mass_kg for b in base.bodies}
        self.com = {b.name: tuple(b.com_m) for b in base.bodies}
        tr = base.transmission
        self.motors = (*tr.capstans, *tr.screw)
        self.offset_key = {**{m: "zero_offset_rad" for m in tr.capstans},
                           **{m: "zero_offset_m" for m in tr.screw}}
        unit = dataclasses.replace(tr, gains=dict.fromkeys(self.motors, 1.0),
                                   zero_offsets=dict.fromkeys(self.motors, 0.0))
        amap = ActuationMap.from_config(dataclasses.replace(base, transmission=unit))
        self.unit_matrix = amap.matrix  # ActuationMap's A: gains 1, offsets 0
        self.amap_names = (amap.motor_names, amap.motor_kinds, amap.tendon_names)
        self.gains = dict(tr.gains)
        self.zero_offsets = dict(tr.zero_offsets)
        # An overlay may only set keys its base has (merge_overlay).
        raw_tr = base.raw.get("transmission")
        self.has_corrections = isinstance(raw_tr, Mapping) and "corrections" in raw_tr

    def apply(self, overlay: dict[str, Any]) -> _Arrays | None:
        """The model arrays of ``base`` with ``overlay`` applied (None: parse instead)."""
        if not set(overlay) <= {"transmission", "elements", "nodes", "bodies"}:
            return None
        k, rest, ends = self.stiffness.copy(), self.rest_length.copy(), self.end_local.copy()
        mass, com = dict(self.mass), dict(self.com)
        gains, offsets = dict(self.gains), dict(self.zero_offsets)
        tr = overlay.get("transmission", {})
        if not set(tr) <= {"corrections"} or (tr and not self.has_corrections):
            return None
        for m, entry in tr.get("corrections", {}).items():
            if m not in gains or not set(entry) <= {"gain", self.offset_key[m]}:
                return None
            if "gain" in entry:
                gains[m] = _checked(entry["gain"], positive=True)
            if self.offset_key[m] in entry:
                offsets[m] = _checked(entry[self.offset_key[m]])
        for item in overlay.get("elements", []):
            i = self.element.get(item.get("name"))
            if i is None or not set(item) <= {"name", "stiffness_N_per_m", "rest_length_m"}:
                return None
            if "stiffness_N_per_m" in item:
                k[i] = _checked(item["stiffness_N_per_m"], positive=True)
            if "rest_length_m" in item:
                rest[i] = _checked(item["rest_length_m"], positive=not self.is_tendon[i],
                                   nonnegative=True)
        for n, entry in overlay.get("nodes", {}).items():
            if n not in self.ends_of or not set(entry) <= {"position_m"}:
                return None
            ends[self.ends_of[n]] = _checked_vector(entry["position_m"])
        for b, entry in overlay.get("bodies", {}).items():
            if b not in mass or not set(entry) <= {"mass_kg", "com_m"}:
                return None
            if "mass_kg" in entry:
                mass[b] = _checked(entry["mass_kg"], positive=True)
            if "com_m" in entry:
                com[b] = _checked_vector(entry["com_m"])
        scalars = (*gains.values(), *offsets.values(), *mass.values(),
                   *(c for v in com.values() for c in v))
        if (np.isnan(k).any() or np.isnan(rest).any() or np.isnan(ends).any()
                or np.isnan(scalars).any()):
            return None  # a value the parser refuses: let it say so
        g = np.array([gains[m] for m in self.motors])
        z = np.array([offsets[m] for m in self.motors])
        matrix = self.unit_matrix * g  # as ActuationMap.from_config
        neutral = rest[self.tendons] - matrix @ z
        amap = ActuationMap(*self.amap_names, neutral, matrix, z)
        return _Arrays(k, rest, ends, mass, com, amap)


def _checked(value: Any, *, positive: bool = False, nonnegative: bool = False) -> float:
    """``value`` as the parser reads a number; NaN where the parser would refuse it."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return math.nan
    x = float(value)
    if not math.isfinite(x) or (positive and not x > 0.0) or (nonnegative and x < 0.0):
        return math.nan
    return x


def _checked_vector(value: Any) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        return (math.nan,) * 3
    return tuple(_checked(v) for v in value)


class _PatchedModel:
    """The statics of one evaluation and load: the compiled kernel on the patched
    arrays (what the batch path uses), and the validated :class:`WristModel`, parsed
    on first use only, for everything else (``equilibrium``: a dwell the batch could
    not solve, the per-dwell path)."""

    def __init__(self, base: WristModel, geometry: Geometry,
                 build: Callable[[], WristModel]) -> None:
        self.geometry = geometry
        self.options = base.options
        self.kernel = None if base.kernel is None else KernelSolver(geometry)
        self.assembly_start = None if base.kernel is None else base.assembly_start
        self._build = build
        self._model: WristModel | None = None

    def equilibrium(self, *args: Any, **kwargs: Any) -> EquilibriumResult:
        """:meth:`WristModel.equilibrium` of the parsed configuration."""
        if self._model is None:
            self._model = self._build()
        return self._model.equilibrium(*args, **kwargs)


@dataclass
class _Equilibria:
    """One recording's equilibria of the last evaluation, per dwell: the state
    (positions (n, nb, 3) [m], rotations (n, nb, 3, 3)), the energy Hessian there
    (n, 6 nb, 6 nb) and the rest length of every element (n, E) [m]."""

    positions: FloatArray
    rotations: FloatArray
    hessian: FloatArray
    rest: FloatArray


class PoseModel:
    """Predicted dwell poses as a function of the parameter values.

    Each dwell's equilibrium starts from its solution of the previous evaluation
    (warm), and on the compiled statics kernel all dwells of a recording are solved in
    one kernel call (:meth:`~wristctl.statics.backend.KernelSolver.solve_many`);
    :meth:`_predict_dwells` is the same prediction one ``model.equilibrium`` per dwell
    (the numpy path; ``tests/test_statics_kernel.py`` holds the two to 1e-12).  The model
    arrays of an evaluation come from the parameters' overlay applied to the parsed
    configuration (:class:`_Patch`), not from re-parsing it.

    :meth:`jacobian` differentiates the residual through the equilibrium (implicit
    function theorem): at an equilibrium ``g(x*, p) = 0``, so
    ``dx*/dp = −H⁻¹ ∂g/∂p`` with ``H`` the energy Hessian of the solve and ``∂g/∂p``
    the gradient's sensitivity at the fixed state (no solve per parameter).

    Parameters
    ----------
    base : WristConfig
        The configuration the parameters modify.
    parameters : sequence of Parameter
        The parameters ``x`` holds, in order.
    recordings : sequence of Dwells
    options : FitOptions
    """

    def __init__(self, base: WristConfig, parameters: Sequence[Parameter],
                 recordings: Sequence[Dwells], options: FitOptions) -> None:
        self.base = base
        self.parameters = list(parameters)
        self.recordings = list(recordings)
        self.options = options
        self.evaluations = 0
        self._warm: list[list[EquilibriumResult | None]] = [[None] * len(r)
                                                            for r in self.recordings]
        # Per recording, the kernel's result buffers of the previous evaluation and
        # whether each holds a Hessian hint (the next batch's starts).
        self._batch: list[tuple[FloatArray, NDArray[np.bool_]] | None] = [
            None] * len(self.recordings)
        self.measured_position = np.concatenate([r.position_m for r in self.recordings])
        self.measured_quaternion = np.concatenate([r.quaternion_wxyz
                                                   for r in self.recordings])
        self._patch = _Patch(base)
        self._mounted: dict[Any, WristModel] = {}  # per load, at the base values
        # The last evaluation: its values, per recording the equilibria and geometry,
        # and its residual.
        self._last: tuple[FloatArray, list[_Equilibria | None], list[Geometry],
                          ActuationMap] | None = None
        self._last_residual: FloatArray | None = None
        self._states: list[_Equilibria | None] = [None] * len(self.recordings)

    def config(self, values: FloatArray) -> WristConfig:
        """The configuration with the parameters set to ``values`` [SI]."""
        overlay = overlay_for(self.parameters, values)
        data = merge_overlay(self.base.raw, overlay, Where("calibration parameters"))
        return parse_wrist_config(data, Where(f"{self.base.source} + fitted parameters"))

    def _arrays(self, values: FloatArray) -> _Arrays | None:
        """The model arrays for ``values`` without parsing (None: parse instead)."""
        return self._patch.apply(overlay_for(self.parameters, values))

    def _base_model(self, load: Any) -> WristModel:
        model = self._mounted.get(load)
        if model is None:
            model = self._mounted[load] = WristModel(
                mounted(self.base, load=load, label="recording load"))
        return model

    def _geometry(self, arrays: _Arrays, load: Any) -> Geometry:
        """The statics arrays of ``arrays`` with ``load`` folded into the palm (as
        :func:`~wristctl.config.wrist.mounted`)."""
        base = self._base_model(load).geometry
        mass, com = arrays.mass, arrays.com
        if load is not None:
            m_load, point = load
            m_palm = mass["palm"]
            m = m_palm + m_load
            mass = {**mass, "palm": m}
            com = {**com, "palm": tuple((c * m_palm + p * m_load) / m
                                        for c, p in zip(com["palm"], point, strict=True))}
        free = base.free_bodies
        return dataclasses.replace(
            base, stiffness=arrays.stiffness, rest_length=arrays.rest_length,
            end_local=arrays.end_local, mass=np.array([mass[b] for b in free]),
            com_local=np.array([com[b] for b in free]))

    def predict(self, values: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Palm positions [m], shape (n, 3), and quaternions, shape (n, 4), per dwell."""
        self.evaluations += 1
        self._last_residual = None
        arrays = self._arrays(values)
        parsed: list[WristConfig] = []

        def config() -> WristConfig:
            if not parsed:
                parsed.append(self.config(values))
            return parsed[0]

        amap = ActuationMap.from_config(config()) if arrays is None else arrays.actuation
        positions, quats = [], []
        models: dict[Any, Any] = {}
        self._states = [None] * len(self.recordings)
        geometries = []
        for k, rec in enumerate(self.recordings):
            model = models.get(rec.load)
            if model is None:
                def build(load: Any = rec.load) -> WristModel:
                    return WristModel(mounted(config(), load=load, label="recording load"))
                if arrays is None:
                    model = models[rec.load] = build()
                else:
                    model = models[rec.load] = _PatchedModel(
                        self._base_model(rec.load), self._geometry(arrays, rec.load), build)
            if model.kernel is None:
                pos, quat = self._predict_dwells(k, rec, model, amap, values)
            else:
                pos, quat = self._predict_batch(k, rec, model, amap, values)
            positions.append(pos)
            quats.append(quat)
            geometries.append(model.geometry)
        self._last = (np.array(values, dtype=float), self._states, geometries, amap)
        return np.concatenate(positions), np.concatenate(quats)

    def _solve_one(self, model: Any, rest: FloatArray, rec: Dwells, i: int,
                   m: FloatArray, values: FloatArray, start: Any) -> EquilibriumResult:
        try:
            return model.equilibrium(rest, rec.gravity_m_s2, start=start)
        except (EquilibriumError, ValueError) as exc:
            raise CalibrationError(
                f"the statics has no equilibrium for dwell {i} of {rec.source} "
                f"(motors {np.round(m, 6).tolist()}) with parameters "
                f"{self.describe(values)}: {exc}"
            ) from exc

    def _predict_dwells(self, k: int, rec: Dwells, model: Any, amap: ActuationMap,
                        values: FloatArray) -> tuple[FloatArray, FloatArray]:
        """One recording's palm poses, one warm-started ``model.equilibrium`` a dwell."""
        positions, quats = [], []
        for i, m in enumerate(rec.motors):
            rest = amap.rest_lengths_from_motors(m)
            eq = self._solve_one(model, rest, rec, i, m, values, self._warm[k][i])
            self._warm[k][i] = eq
            positions.append(eq.palm_position)
            quats.append(eq.palm_quaternion)
        eqs = self._warm[k]
        if eqs and all(e is not None for e in eqs):
            self._states[k] = _Equilibria(
                np.array([e.positions for e in eqs]), np.array([e.rotations for e in eqs]),
                np.array([e.hessian for e in eqs]), np.array([e.rest_length_all for e in eqs]))
        return np.array(positions).reshape(-1, 3), np.array(quats).reshape(-1, 4)

    def _predict_batch(self, k: int, rec: Dwells, model: Any, amap: ActuationMap,
                       values: FloatArray) -> tuple[FloatArray, FloatArray]:
        """One recording's palm poses, all dwells in one compiled call."""
        kern = model.kernel
        assert kern is not None
        geom = model.geometry
        motors = np.asarray(rec.motors, dtype=float).reshape(-1, amap.n_motors)
        n = motors.shape[0]
        if np.isfinite(motors).all():
            tendon_rest = amap.neutral + motors @ amap.matrix.T  # all dwells at once
        else:  # the per-dwell call says which dwell is not finite
            tendon_rest = np.array([amap.rest_lengths_from_motors(m) for m in motors])
        rest = np.repeat(geom.rest_length[None, :], n, axis=0)
        rest[:, geom.tendons] = tendon_rest
        g = np.array(rec.gravity_m_s2, dtype=float).reshape(3)
        warm = self._batch[k]
        if warm is None or warm[0].shape[0] != n:
            starts = np.repeat(model.assembly_start[None, :], n, axis=0)
            hint = np.zeros(n, dtype=np.bool_)
            cold = True
        else:
            starts, hint = warm
            cold = False
        status, _, has_hint, bufs = kern.solve_many(
            rest, g, starts, hint, model.options, escape_saddles=cold)
        bad = np.flatnonzero((status != 0) | (tendon_rest < 0.0).any(axis=1))
        for i in bad.tolist():
            # The per-dwell path's exact semantics (continuation, messages) for the
            # few that fail here.
            start = None if cold else kern.solution_from_buffer(starts[i], bool(hint[i]))
            eq = self._solve_one(model, tendon_rest[i], rec, i, motors[i], values, start)
            row, h = kern.start_of(eq.solution)
            bufs[i] = 0.0
            bufs[i, :row.shape[0]] = row[:bufs.shape[1]]
            has_hint[i] = h
            if row.shape[0] < bufs.shape[1]:  # not a kernel result: no Hessian in it
                kern.view(bufs, "hessian")[i] = eq.hessian
        self._batch[k] = (bufs, has_hint)
        self._states[k] = _Equilibria(kern.view(bufs, "positions"),
                                      kern.view(bufs, "rotations"),
                                      kern.view(bufs, "hessian"), rest)
        p = geom.palm
        pos = kern.view(bufs, "positions")[:, p]
        quat = quaternions_from_matrices(kern.view(bufs, "rotations")[:, p])
        return pos, quat

    def errors(self, values: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Per-dwell (orientation error [deg], position error [mm]), each (n, 3)."""
        pos, quat = self.predict(values)
        dq = quaternions_multiply(self.measured_quaternion, _conjugate(quat))
        angle_deg = np.degrees(rotation_vectors_from_quaternions(dq))
        return angle_deg, (self.measured_position - pos) * 1e3

    def residual(self, values: FloatArray) -> FloatArray:
        """The weighted residual vector, shape (6 n,)."""
        ori, pos = self.errors(values)
        o = self.options
        r = np.concatenate([(ori * o.orientation_weight_per_deg).ravel(),
                            (pos * o.position_weight_per_mm).ravel()])
        self._last_residual = r
        return r

    def jacobian(self, values: FloatArray, columns: Sequence[int], scale: FloatArray,
                 upper: FloatArray | None = None) -> FloatArray:
        """∂ residual / ∂ z at ``values`` for ``x[columns] = values[columns] + z · scale[columns]``.

        Through the equilibria of the evaluation at ``values`` (evaluated first unless
        it was the last one): per dwell ``dx*/dp = −H⁻¹ ∂g/∂p``, ``∂g/∂p`` from the
        gradient's dependence on the model arrays at the fixed state, and the arrays'
        dependence on ``p`` by a central difference of :class:`_Patch` (the arrays
        are linear in every parameter but the palm mass under a hung load, where the
        difference is second-order accurate).
        Where the arrays come from parsing (an overlay :class:`_Patch` does not
        read), a forward difference of the residual instead (:func:`jacobian`).

        Parameters
        ----------
        values : ndarray, shape (n_parameters,)
            [SI].
        columns : sequence of int
            The parameters to differentiate by.
        scale : ndarray, shape (n_parameters,)
            Step of ``z`` per parameter [SI].
        upper : ndarray, shape (n_parameters,), optional
            Upper bounds [SI]; the difference fallback steps backwards past them.

        Returns
        -------
        ndarray, shape (6 n_dwells, len(columns))
        """
        values = np.asarray(values, dtype=float)
        cols = list(columns)
        if self._arrays(values) is None:
            return self._difference_jacobian(values, cols, scale, upper)
        if (self._last is None or not np.array_equal(self._last[0], values)
                or any(s is None for s in self._last[1])):
            self.residual(values)
        _, states, geometries, _ = self._last
        if any(s is None for s in states):  # pragma: no cover - every path records them
            return self._difference_jacobian(values, cols, scale, upper)
        o = self.options
        plus, minus = [], []
        for j in cols:
            e = np.zeros_like(values)
            e[j] = _SENSITIVITY_STEP * scale[j]
            plus.append(self._arrays(values + e))
            minus.append(self._arrays(values - e))
        if any(a is None for a in (*plus, *minus)):  # a step past what parses
            return self._difference_jacobian(values, cols, scale, upper)
        ori_rows, pos_rows = [], []
        for k, rec in enumerate(self.recordings):
            st, geom = states[k], geometries[k]
            motors = np.asarray(rec.motors, dtype=float).reshape(len(rec), -1)
            dgrad = np.empty((len(rec), 6 * geom.n_free, len(cols)))
            kin = _Kinematics(geom, st, np.array(rec.gravity_m_s2, dtype=float))
            for c, (j, ap, am) in enumerate(zip(cols, plus, minus, strict=True)):
                gp, gm = self._geometry(ap, rec.load), self._geometry(am, rec.load)
                h = 2.0 * _SENSITIVITY_STEP * scale[j]  # [SI]
                rest_p = _dwell_rest(gp, ap.actuation, motors)
                rest_m = _dwell_rest(gm, am.actuation, motors)
                dgrad[:, :, c] = kin.gradient_sensitivity(
                    (gp.stiffness - gm.stiffness) / h, (rest_p - rest_m) / h,
                    (gp.end_local - gm.end_local) / h, (gp.mass - gm.mass) / h,
                    (gp.com_local - gm.com_local) / h)
            dx = -np.linalg.solve(st.hessian, dgrad)  # (n, 6 nb, m)
            p = 6 * geom.palm
            dr, dphi = dx[:, p:p + 3], dx[:, p + 3:p + 6]
            ori_rows.append(_orientation_rows(st.rotations[:, geom.palm],
                                              self._measured(k), dphi))
            pos_rows.append(-1e3 * dr)
        ori = np.concatenate(ori_rows) * (math.degrees(1.0) * o.orientation_weight_per_deg)
        pos = np.concatenate(pos_rows) * o.position_weight_per_mm
        J = np.concatenate([ori.reshape(-1, len(cols)), pos.reshape(-1, len(cols))])
        return J * scale[cols]

    def _measured(self, k: int) -> FloatArray:
        a = sum(len(r) for r in self.recordings[:k])
        return self.measured_quaternion[a:a + len(self.recordings[k])]

    def _difference_jacobian(self, values: FloatArray, cols: list[int], scale: FloatArray,
                             upper: FloatArray | None) -> FloatArray:
        """Forward differences of the residual (one evaluation per column)."""
        def fun(z: FloatArray) -> FloatArray:
            x = values.copy()
            x[cols] += z * scale[cols]
            return self.residual(x)

        known = (self._last is not None and self._last_residual is not None
                 and np.array_equal(self._last[0], values))
        r0 = self._last_residual if known else None
        hi = None if upper is None else (upper[cols] - values[cols]) / scale[cols]
        return jacobian(fun, np.zeros(len(cols)), r0, hi)

    def describe(self, values: FloatArray) -> str:
        """``name = value unit`` for every parameter (display units)."""
        return ", ".join(f"{p.name} = {v * p.display:.6g} {p.unit}".rstrip()
                         for p, v in zip(self.parameters, values, strict=True))


def _dwell_rest(geom: Geometry, amap: ActuationMap, motors: FloatArray) -> FloatArray:
    """Every element's rest length per dwell (n, E) [m]: tendons from the motors."""
    rest = np.repeat(geom.rest_length[None, :], motors.shape[0], axis=0)
    rest[:, geom.tendons] = amap.neutral + motors @ amap.matrix.T
    return rest


class _Kinematics:
    """The elements at fixed equilibrium states, vectorised over the dwells: what the
    gradient's sensitivity to the model arrays needs (:mod:`wristctl.statics.energy`'s
    quantities)."""

    def __init__(self, geom: Geometry, st: _Equilibria, gravity: FloatArray) -> None:
        E, nb = geom.n_elements, geom.n_free
        self.geom, self.st, self.gravity = geom, st, gravity
        self.body = geom.end_body
        self.free = np.flatnonzero(self.body < nb)
        R, r = st.rotations, st.positions
        arms = np.repeat(geom.end_local[None], R.shape[0], axis=0)
        f = self.free
        arms[:, f] = np.einsum("nejk,ek->nej", R[:, self.body[f]], geom.end_local[f])
        ends = arms.copy()
        ends[:, f] += r[:, self.body[f]]
        d = ends[:, E:] - ends[:, :E]
        self.L = np.sqrt(np.einsum("nei,nei->ne", d, d))
        self.u = d / np.maximum(self.L, 1e-15)[:, :, None]
        self.arms = arms
        stretch = self.L - st.rest
        self.active = (stretch > 0.0) | geom.compressive
        self.stretch = stretch
        self.k_act = np.where(self.active, geom.stiffness, 0.0)
        self.T = self.k_act * stretch
        self.W = self._rows(self.u, np.cross(arms[:, :E], self.u),
                            np.cross(arms[:, E:], self.u))

    def _rows(self, t: FloatArray, rot_a: FloatArray, rot_b: FloatArray) -> FloatArray:
        """Per element the 6 nb row of ``−[t, rot_a]`` on end a's body and
        ``+[t, rot_b]`` on end b's (the length gradient for ``t = u``), (n, E, 6 nb)."""
        geom = self.geom
        E, nb = geom.n_elements, geom.n_free
        out = np.zeros((t.shape[0], E, 6 * nb))
        for side, sign, rot in ((0, -1.0, rot_a), (1, 1.0, rot_b)):
            for e in range(E):
                b = self.body[side * E + e]
                if b < nb:
                    out[:, e, 6 * b:6 * b + 3] += sign * t[:, e]
                    out[:, e, 6 * b + 3:6 * b + 6] += sign * rot[:, e]
        return out

    def gradient_sensitivity(self, d_stiffness: FloatArray, d_rest: FloatArray,
                             d_end_local: FloatArray, d_mass: FloatArray,
                             d_com: FloatArray) -> FloatArray:
        """∂(energy gradient)/∂p at the fixed states, (n, 6 nb), for the arrays'
        derivatives ``d_*`` (shapes of :class:`Geometry`'s, ``d_rest`` per dwell).

        Elastic: ``g = Σ T_e w_e`` (``w_e`` the length gradient), ``T = k (L − L0)``
        where active; gravity: ``−m g`` on a body and ``−(R c) × m g`` on its rotation.
        Contacts do not depend on the parameters.
        """
        geom, st = self.geom, self.st
        E, nb = geom.n_elements, geom.n_free
        n = st.positions.shape[0]
        dT = np.where(self.active, d_stiffness * self.stretch - self.k_act * d_rest, 0.0)
        out = np.einsum("ne,nef->nf", dT, self.W)
        if np.any(d_end_local):
            f = self.free
            dends = np.repeat(d_end_local[None], n, axis=0)
            dends[:, f] = np.einsum("nejk,ek->nej", st.rotations[:, self.body[f]],
                                    d_end_local[f])
            darm = np.zeros_like(dends)
            darm[:, f] = dends[:, f]
            dd = dends[:, E:] - dends[:, :E]
            dL = np.einsum("nei,nei->ne", self.u, dd)
            du = (dd - self.u * dL[:, :, None]) / np.maximum(self.L, 1e-15)[:, :, None]
            arms, u = self.arms, self.u
            dW = self._rows(du, np.cross(darm[:, :E], u) + np.cross(arms[:, :E], du),
                            np.cross(darm[:, E:], u) + np.cross(arms[:, E:], du))
            out += np.einsum("ne,nef->nf", self.k_act * dL, self.W)
            out += np.einsum("ne,nef->nf", self.T, dW)
        if np.any(d_mass) or np.any(d_com):
            g = self.gravity
            R = st.rotations
            com_arm = np.einsum("nbjk,bk->nbj", R, geom.com_local)
            dcom_arm = np.einsum("nbjk,bk->nbj", R, d_com)
            grav = out.reshape(n, nb, 6)
            grav[:, :, :3] -= d_mass[None, :, None] * g
            grav[:, :, 3:] -= (np.cross(dcom_arm, geom.mass[None, :, None] * g)
                               + np.cross(com_arm, d_mass[None, :, None] * g))
        return out


def _orientation_rows(R_model: FloatArray, q_meas: FloatArray, dphi: FloatArray) -> FloatArray:
    """∂(rotation vector of ``q_meas ⊗ q_model*``) [rad] for world-frame rotation
    increments ``dphi`` of the model palm (``R ← exp([δφ]×) R``): ``−J_r⁻¹(θ) δφ``.

    Parameters
    ----------
    R_model : ndarray, shape (n, 3, 3)
    q_meas : ndarray, shape (n, 4)
    dphi : ndarray, shape (n, 3, m)

    Returns
    -------
    ndarray, shape (n, 3, m)
    """
    q = quaternions_from_matrices(R_model)
    theta = rotation_vectors_from_quaternions(quaternions_multiply(q_meas, _conjugate(q)))
    t = np.linalg.norm(theta, axis=1)
    small = t < 1e-4
    ts = np.where(small, 1.0, t)
    coef = np.where(small, 1.0 / 12.0 + t * t / 720.0,
                    1.0 / ts ** 2 - (1.0 + np.cos(ts)) / (2.0 * ts * np.sin(ts)))
    K = np.zeros((len(t), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -theta[:, 2], theta[:, 1], -theta[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = theta[:, 2], -theta[:, 1], theta[:, 0]
    Jinv = np.eye(3) + 0.5 * K + coef[:, None, None] * (K @ K)
    return -(Jinv @ dphi)
