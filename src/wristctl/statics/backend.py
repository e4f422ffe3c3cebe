"""Which implementation solves the statics: the compiled kernel or the numpy reference.

``WRISTCTL_STATICS`` selects it (README *Statics backends and speed*): ``numba`` (the default)
solves with :mod:`wristctl.statics.kernel`; ``numpy`` with the reference
:func:`wristctl.statics.solver.solve_equilibrium`.  When numba cannot be imported the
numpy path is used and a warning says so once on stderr.  Both paths take the same
arguments, return the same :class:`~wristctl.statics.solver.Solution` and raise the
same exceptions; ``tests/test_kernel.py`` holds them to the same equilibria.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wristctl.errors import EquilibriumError
from wristctl.statics.contact import ContactKinematics
from wristctl.statics.energy import Evaluation, Geometry
from wristctl.statics.solver import Solution, SolverOptions, solve_equilibrium

FloatArray = NDArray[np.float64]
ENV_VAR = "WRISTCTL_STATICS"
BACKENDS = ("numba", "numpy")

SolveFunction = Callable[..., Solution]

_warned = False


def backend_name() -> str:
    """The selected backend, ``"numba"`` or ``"numpy"`` (numba falls back to numpy when
    it cannot be imported).

    Raises
    ------
    ValueError
        ``WRISTCTL_STATICS`` holds something other than ``numba`` or ``numpy``.
    """
    global _warned
    wanted = os.environ.get(ENV_VAR, "numba").strip().lower() or "numba"
    if wanted not in BACKENDS:
        raise ValueError(f"{ENV_VAR} must be one of {BACKENDS}, got {wanted!r}")
    if wanted == "numpy":
        return "numpy"
    try:
        import wristctl.statics.kernel  # noqa: F401
    except ImportError as exc:
        if not _warned:
            _warned = True
            sys.stderr.write(
                f"wristctl: numba is not available ({exc}); the statics use the numpy "
                f"reference path (slower; set {ENV_VAR}=numpy to silence this)\n"
            )
        return "numpy"
    return "numba"


def solver_for(geom: Geometry) -> SolveFunction:
    """The solve function of the selected backend for one geometry.

    Returns a callable with the signature of
    :func:`~wristctl.statics.solver.solve_equilibrium`.
    """
    if backend_name() == "numpy":
        return solve_equilibrium
    return KernelSolver(geom)


class KernelSolver:
    """:func:`~wristctl.statics.solver.solve_equilibrium` through the compiled kernel.

    The geometry's flat arrays are packed once (:func:`wristctl.statics.kernel.pack`),
    and so is the layout of the kernel's flat result buffer.

    Parameters
    ----------
    geom : Geometry
    """

    def __init__(self, geom: Geometry) -> None:
        from wristctl.statics import kernel

        self._kernel = kernel
        self._solve = kernel.solve
        self.geometry = geom
        self.arrays = kernel.pack(geom)
        self.palm = int(geom.palm)
        self.kc = float(geom.contacts.stiffness)
        nb, E = geom.n_free, geom.n_elements
        n = 6 * nb
        self._no_hint = np.zeros((n, n))
        self._shapes = {"rest_length": (E,), "gravity": (3,), "force": (3,),
                        "torque": (3,), "positions": (nb, 3), "rotations": (nb, 3, 3),
                        "hessian_hint": (n, n)}
        lay = kernel.layout(nb, E, int(geom.contacts.offset.shape[0]))
        self._views = {name: (start, start + int(np.prod(shape)), shape)
                       for name, (start, shape) in lay.items() if name != "_size"}

    def __call__(
        self,
        geom: Geometry,
        rest_length: FloatArray,
        gravity: FloatArray,
        force: FloatArray,
        torque: FloatArray,
        positions: FloatArray,
        rotations: FloatArray,
        options: SolverOptions,
        hessian_hint: FloatArray | None = None,
        escape_saddles: bool = True,
    ) -> Solution:
        """Solve; arguments, result and exceptions as :func:`solve_equilibrium`.

        Raises
        ------
        ValueError
            ``geom`` is not the geometry this solver was built for, or an argument has
            the wrong shape.
        EquilibriumError
            As the reference (same messages).
        """
        if geom is not self.geometry:
            raise ValueError("KernelSolver was built for another geometry")
        sh = self._shapes
        rest = _array(rest_length, sh["rest_length"], "rest_length")
        g = _array(gravity, sh["gravity"], "gravity")
        f = _array(force, sh["force"], "force")
        t = _array(torque, sh["torque"], "torque")
        r0 = _array(positions, sh["positions"], "positions")
        R0 = _array(rotations, sh["rotations"], "rotations")
        if hessian_hint is None:
            hint, use_hint = self._no_hint, False
        else:
            hint, use_hint = _array(hessian_hint, sh["hessian_hint"], "hessian_hint"), True
        (status, iterations, escapes, res_f, res_m, energy, has_H_ev, has_H_last, r, R,
         buf) = self._solve(
            self.arrays, self.palm, self.kc, rest, g, f, t, r0, R0,
            float(options.force_tolerance_N), float(options.moment_tolerance_Nm),
            int(options.max_iterations), hint, use_hint, bool(escape_saddles),
        )
        if status:
            raise EquilibriumError(_message(status, iterations, escapes, res_f, res_m, options))
        evaluation = KernelEvaluation(geom, energy, buf, self._views, has_H_ev)
        if not has_H_last:
            last = None
        elif use_hint and iterations == 0:
            last = hessian_hint  # no step taken: the hint itself, as the reference
        else:
            last = _view(buf, self._views["last_hessian"])
        return Solution(r, R, evaluation, iterations, res_f, res_m, last)

    def condensed_stiffness(self, hessian: FloatArray) -> FloatArray:
        """Condensed 6×6 palm stiffness (Schur complement) of a Hessian, in the kernel.

        Parameters
        ----------
        hessian : ndarray, shape (6·n_free, 6·n_free)
            [N/m, N/rad, N·m/rad] blocks as :attr:`Evaluation.hessian`.

        Returns
        -------
        ndarray, shape (6, 6)
        """
        n = 6 * self.geometry.n_free
        return self._kernel.condensed_stiffness(_array(hessian, (n, n), "hessian"), self.palm)


def _view(buf: FloatArray, where: tuple[int, int, tuple[int, ...]]) -> FloatArray:
    a, b, shape = where
    return buf[a:b].reshape(shape)


def _field(name: str) -> property:
    def get(self: KernelEvaluation) -> FloatArray:
        return _view(self._buf, self._views[name])

    return property(get, doc=f"View of the kernel result buffer: ``{name}``.")


class KernelEvaluation(Evaluation):
    """An :class:`~wristctl.statics.energy.Evaluation` over the kernel's flat result
    buffer: its arrays are views made on access (making all of them for every solve
    costs more than the solve's arithmetic), with the same names, shapes and values
    as the reference's.

    Parameters
    ----------
    geom : Geometry
    energy : float
        [J]
    buf : ndarray
        :func:`wristctl.statics.kernel.solve`'s result buffer.
    views : dict
        ``name → (start, stop, shape)`` of the buffer's fields.
    has_hessian : bool
        The buffer holds the Hessian of this state.
    """

    __slots__ = ("_buf", "_has_H", "_views")

    def __init__(self, geom: Geometry, energy: float, buf: FloatArray,
                 views: dict[str, tuple[int, int, tuple[int, ...]]],
                 has_hessian: bool) -> None:
        self._geom = geom
        self.energy = energy
        self._buf = buf
        self._views = views
        self._has_H = has_hessian
        self._B = None
        self._H = None

    gradient = _field("gradient")
    ends_world = _field("ends")
    _arms = _field("arms")
    lengths = _field("lengths")
    stretch = _field("stretch")
    tensions = _field("tensions")
    directions = _field("directions")
    active_stiffness = _field("active_stiffness")
    _M = _field("M")
    contact_forces = _field("contact_forces")

    @property
    def contact(self) -> ContactKinematics:  # type: ignore[override]
        """Gaps and their derivatives (views of the buffer)."""
        b, v = self._buf, self._views
        return ContactKinematics(_view(b, v["gap"]), _view(b, v["normal"]),
                                 _view(b, v["lever"]), _view(b, v["y"]), _view(b, v["rows"]))

    @property
    def hessian(self) -> FloatArray:  # type: ignore[override]
        """Exact Hessian, shape (6·n_free, 6·n_free): the kernel's, or the reference's
        formula when the kernel did not compute one."""
        if self._has_H:
            return _view(self._buf, self._views["hessian"])
        return Evaluation.hessian.fget(self)  # type: ignore[attr-defined]


def _message(status: int, iteration: int, escapes: int, res_f: float, res_m: float,
             options: SolverOptions) -> str:
    """The reference solver's exception text for a kernel status code."""
    k = _kernel_module()
    if status == k.STATUS_NON_FINITE:
        return f"non-finite residual after {iteration} iterations"
    if status == k.STATUS_SADDLE:
        return (f"converged to a saddle point after {iteration} iterations and "
                f"{escapes} escape(s): no iterations left to leave it")
    if status == k.STATUS_LINE_SEARCH:
        return (f"line search failed at iteration {iteration}: residual force {res_f:.3e} N, "
                f"moment {res_m:.3e} N·m (the energy does not decrease along the Newton step)")
    if status == k.STATUS_NO_CONVERGENCE:
        tol_f, tol_m = options.force_tolerance_N, options.moment_tolerance_Nm
        return (f"no equilibrium after {options.max_iterations} iterations: residual force "
                f"{res_f:.3e} N (tolerance {tol_f:g}), moment {res_m:.3e} N·m (tolerance "
                f"{tol_m:g})")
    if status == k.STATUS_REGULARISATION:
        return "could not regularise the Hessian (non-finite entries?)"
    return f"statics kernel returned the unknown status {status}"


def _kernel_module() -> Any:
    from wristctl.statics import kernel

    return kernel


def _array(value: Any, shape: tuple[int, ...], name: str) -> FloatArray:
    """``value`` as a writable, C-contiguous float64 array (one kernel type signature:
    numba types a read-only or strided array differently and would compile again).
    The kernel never writes to its inputs, so a conforming array is passed as is."""
    a = value
    if not (type(a) is np.ndarray and a.dtype == _F64 and a.flags.c_contiguous
            and a.flags.writeable):
        a = np.array(value, dtype=np.float64, order="C")
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    return a


_F64 = np.dtype(np.float64)
