"""Which implementation solves the statics: the compiled kernel or the numpy reference.

``WRISTCTL_STATICS`` selects it (``docs/statics.md``, *The compiled kernel*): ``numba``
(the default) solves with :mod:`wristctl.statics.kernel`; ``numpy`` with the reference
:func:`wristctl.statics.solver.solve_equilibrium`.  When numba cannot be imported the
numpy path is used and a warning says so once on stderr.  Both paths take the same
arguments, return the same :class:`~wristctl.statics.solver.Solution` and raise the
same exceptions; ``tests/test_statics_kernel.py`` holds them to the same equilibria.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wristctl.errors import EquilibriumError
from wristctl.interrupts import deferring
from wristctl.statics.contact import ContactKinematics, ContactSet
from wristctl.statics.energy import Evaluation, Geometry
from wristctl.statics.kernel_cache import (
    kernel_cache_is_cold,
    note_warm_cache,
    start_background_compile,
)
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
        import_kernel()
    except ImportError as exc:
        if not _warned:
            _warned = True
            sys.stderr.write(
                f"wristctl: numba is not available ({exc}); the statics use the numpy "
                f"reference path (slower; set {ENV_VAR}=numpy to silence this)\n"
            )
        return "numpy"
    return "numba"


#: numba's modules that probe for an optional library at import, with the module
#: each probe imports (see :func:`import_kernel`).
_NUMBA_PROBES = {"numba.np.arraymath": "scipy.linalg.cython_blas",
                 "numba.core.typing.cffi_utils": "cffi"}


def import_kernel() -> Any:
    """The compiled kernel's module, numba's optional-library probes refused.

    Two of numba's modules, imported when the first cached function loads, probe at
    import for libraries the kernel never uses: its array maths imports
    ``scipy.linalg.cython_blas`` (and with it all of ``scipy.linalg``) to ask whether
    BLAS is there (0.2–0.3 s), its typing imports ``cffi`` and ``pycparser`` where they
    are installed (they are not wristctl's dependencies; 0.06–0.09 s) to type cffi
    functions: up to 0.4 s of every command's start.  The kernel does its own
    linear algebra (no ``np.dot``, ``@`` or ``np.linalg`` inside it) and calls no cffi
    function.  So those two modules are imported here with the probes' imports refused
    (a ``None`` entry in ``sys.modules``, Python's own way to block one): numba then
    compiles ``np.convolve``/``np.correlate`` with a loop instead of a BLAS inner
    product and cannot type cffi functions, in this process only.  The entries are
    removed at once: a later ``import scipy.linalg`` or ``import cffi`` works as usual.
    A probe whose library was imported before is left alone.

    Raises
    ------
    ImportError
        numba cannot be imported.
    """
    import importlib

    for module, probe in _NUMBA_PROBES.items():
        if module in sys.modules or probe in sys.modules:
            continue
        sys.modules[probe] = None  # type: ignore[assignment]
        try:
            importlib.import_module(module)
        finally:
            del sys.modules[probe]
    # By its full name, so that an import that fails (or is blocked) raises here.
    return importlib.import_module("wristctl.statics.kernel")


def solver_for(geom: Geometry) -> SolveFunction:
    """The solve function of the selected backend for one geometry.

    Under ``WRISTCTL_KERNEL_COMPILE=background`` (``wristctl run``'s default) with
    ``WRISTCTL_STATICS`` unset, a process that finds numba's cache of the kernel cold
    at its first model solves on the numpy reference for its whole life (every later
    model too), and :func:`~wristctl.statics.kernel_cache.start_background_compile`
    fills the cache for the next one.

    Returns a callable with the signature of
    :func:`~wristctl.statics.solver.solve_equilibrium`.

    Raises
    ------
    ValueError
        ``WRISTCTL_STATICS`` or ``WRISTCTL_KERNEL_COMPILE`` holds a value not allowed.
    """
    global _defer_to_numpy
    background = _compiles_in_background()
    if _defer_to_numpy is None and background and not os.environ.get(ENV_VAR, "").strip():
        # Decided once: every later model of the process (the virtual wrist's plant,
        # built after the scene's) solves where the first one did.  Before numba is
        # imported: on a cache never seen warm (kernel_cache.warm_stamp) it is not.
        _defer_to_numpy = start_background_compile(import_kernel)
    name = "numpy" if _defer_to_numpy else backend_name()
    if name == "numba":
        missing = _kernel_lacks(geom.contacts)
        if missing:
            # Physics the kernel does not have solves on the reference, which says so
            # once per feature (statics.md, Finite plate faces and Friction).
            for notice in sorted(missing - _REFERENCE_ONLY_SAID):
                sys.stderr.write(f"wristctl: {notice}\n")
            _REFERENCE_ONLY_SAID.update(missing)
            name = "numpy"
    _HANDED_OUT.add(name)
    if name == "numpy":
        return solve_equilibrium
    return KernelSolver(geom)


def backend_in_use() -> str | None:
    """The backend the models of this process solve on (``"numba"``, ``"numpy"``, or
    both joined by ``+`` when they differ), None before any model was built: what a
    run's summary reports as ``statics_backend``."""
    return "+".join(sorted(_HANDED_OUT)) or None


#: Names :func:`solver_for` handed out in this process.
_HANDED_OUT: set[str] = set()

#: This process solves on numpy while the kernel compiles elsewhere (None: not decided).
_defer_to_numpy: bool | None = None

COMPILE_ENV_VAR = "WRISTCTL_KERNEL_COMPILE"
COMPILE_MODES = ("foreground", "background")


def _compiles_in_background() -> bool:
    """``WRISTCTL_KERNEL_COMPILE`` is ``background`` (a backend asked for by name,
    ``WRISTCTL_STATICS=numba``, still means: the kernel, compiled now if need be)."""
    mode = os.environ.get(COMPILE_ENV_VAR, "foreground").strip().lower() or "foreground"
    if mode not in COMPILE_MODES:
        raise ValueError(f"{COMPILE_ENV_VAR} must be one of {COMPILE_MODES}, got {mode!r}")
    return mode == "background"


#: The notices :func:`solver_for` has given (each once per process).
_REFERENCE_ONLY_SAID: set[str] = set()


def _kernel_lacks(cs: ContactSet) -> set[str]:
    """A notice per contact physics of ``cs`` that the compiled kernel does not have."""
    out = set()
    if cs.face_radius is not None:
        out.add("finite plate faces (contact.face_band_m) are solved on the numpy "
                "reference path (the compiled kernel has infinite planes only; slower)")
    if cs.friction_coefficient > 0.0:
        out.add("contact friction (contact.friction_coefficient > 0) is solved on the numpy "
                "reference path (the compiled kernel has no friction; slower)")
    return out


class KernelSolver:
    """:func:`~wristctl.statics.solver.solve_equilibrium` through the compiled kernel.

    The geometry's flat arrays are packed once (:func:`wristctl.statics.kernel.pack`),
    and so is the layout of the kernel's flat result buffer.  :meth:`solve_prepared`
    is the unchecked entry point of :class:`~wristctl.statics.model.WristModel`, whose
    warm starts pass the previous result's buffer as is.

    Parameters
    ----------
    geom : Geometry
    """

    def __init__(self, geom: Geometry) -> None:
        kernel = _kernel_module()
        self._kernel = kernel
        self._solve = kernel.solve
        _announce_compile()
        self.geometry = geom
        self.packed = kernel.pack(geom)
        self.palm = int(geom.palm)
        self.kc = float(geom.contacts.stiffness)
        nb, E = geom.n_free, geom.n_elements
        n = 6 * nb
        self._shapes = {"rest_length": (E,), "gravity": (3,), "force": (3,),
                        "torque": (3,), "positions": (nb, 3), "rotations": (nb, 3, 3),
                        "hessian_hint": (n, n)}
        lay = kernel.layout(nb, E, int(geom.contacts.offset.shape[0]))
        self._views = {name: (start, start + int(np.prod(shape)), shape)
                       for name, (start, shape) in lay.items() if name != "_size"}
        C = int(geom.contacts.offset.shape[0])
        if (self._views["hessian"][0] - self._views["last_hessian"][1]
                != kernel.ev_size(nb, E, C)):  # the kernel does not check its indices
            raise AssertionError("kernel.layout and kernel.ev_size disagree")
        _load_lazy_entry_points(self)
        self._cache_noted = False  # see solve_prepared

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
        hint = None if hessian_hint is None else _array(
            hessian_hint, sh["hessian_hint"], "hessian_hint")
        start = self._kernel.start_buffer(r0, R0, hint)
        return self.solve_prepared(rest, g, f, t, start, hint is not None, options,
                                   escape_saddles, hessian_hint)

    def solve_prepared(self, rest: FloatArray, gravity: FloatArray, force: FloatArray,
                       torque: FloatArray, start: FloatArray, use_hint: bool,
                       options: SolverOptions, escape_saddles: bool,
                       hint_object: FloatArray | None = None) -> Solution:
        """The solve with arguments already in the kernel's form (no checks).

        Parameters
        ----------
        rest, gravity, force, torque : ndarray
            C-contiguous float64, shapes (E,), (3,), (3,), (3,) [m, m/s², N, N·m].
        start : ndarray
            :func:`wristctl.statics.kernel.start_buffer`, or the buffer of a previous
            result of this solver (:meth:`start_of`).
        use_hint : bool
            ``start`` holds a Hessian hint to use for the first step.
        options : SolverOptions
        escape_saddles : bool
        hint_object : ndarray, optional
            Returned as ``last_hessian`` when no step is taken (the reference returns
            the hint it was given); a view of ``start`` when None.

        Raises
        ------
        EquilibriumError
            As the reference (same messages).
        """
        (status, iterations, escapes, res_f, res_m, energy, has_H_ev, has_H_last,
         buf) = self._solve(
            self.packed[0], self.packed[1], self.palm, self.kc, rest, gravity, force, torque,
            start, use_hint, float(options.force_tolerance_N),
            float(options.moment_tolerance_Nm), int(options.max_iterations),
            bool(escape_saddles), False,
        )
        if status:
            raise EquilibriumError(_message(status, iterations, escapes, res_f, res_m, options))
        if not self._cache_noted:
            # Every entry point a command uses has now been loaded or compiled: leave
            # the warm stamp for the next command's cold test (kernel_cache).
            self._cache_noted = True
            note_warm_cache(self._kernel)
        v = self._views
        evaluation = KernelEvaluation(self.geometry, energy, buf, v, has_H_ev, self)
        if not has_H_last:
            last = None
        elif use_hint and iterations == 0 and hint_object is not None:
            last = hint_object  # no step taken: the hint itself, as the reference
        else:
            last = _view(buf, v["last_hessian"])
        return _solution(_view(buf, v["positions"]), _view(buf, v["rotations"]), evaluation,
                         iterations, res_f, res_m, last)

    def solve_many(self, rest: FloatArray, gravity: FloatArray, starts: FloatArray,
                   use_hint: NDArray[np.bool_], options: SolverOptions,
                   escape_saddles: bool) -> tuple[NDArray[np.int64], NDArray[np.int64],
                                                  NDArray[np.bool_], FloatArray]:
        """Many unloaded solves of this geometry in one kernel call (no checks).

        Parameters
        ----------
        rest : ndarray, shape (N, E)
            Rest length of every element per input [m], C-contiguous float64.
        gravity : ndarray, shape (3,)
            [m/s²], shared.
        starts : ndarray, shape (N, S)
            Start buffers (:func:`wristctl.statics.kernel.start_buffer` rows, or the
            ``bufs`` of a previous call).
        use_hint : ndarray of bool, shape (N,)
        options : SolverOptions
        escape_saddles : bool

        Returns
        -------
        status, iterations : ndarray of int, shape (N,)
            ``status`` 0 for a converged input; any other value is a failure, which
            :meth:`solve_prepared` on that input raises with its message.
        has_hint : ndarray of bool, shape (N,)
        bufs : ndarray, shape (N, size)
            Result buffers in :func:`wristctl.statics.kernel.layout` order (views:
            :meth:`view`).
        """
        return self._kernel.solve_batch(
            self.packed[0], self.packed[1], self.palm, self.kc, rest, gravity, _ZERO3,
            _ZERO3, starts, use_hint, float(options.force_tolerance_N),
            float(options.moment_tolerance_Nm), int(options.max_iterations),
            bool(escape_saddles))

    def view(self, bufs: FloatArray, name: str) -> FloatArray:
        """Field ``name`` (:func:`wristctl.statics.kernel.layout`) of result buffers of
        shape (N, size), shape (N, *field shape)."""
        a, b, shape = self._views[name]
        return bufs[:, a:b].reshape((bufs.shape[0], *shape))

    @property
    def arrays(self) -> tuple[FloatArray, ...]:
        """The model arrays of :func:`wristctl.statics.kernel._evaluate` (tests, tools)."""
        return self._kernel.arrays_of(self.packed)

    def start_of(self, solution: Solution | None) -> tuple[FloatArray, bool]:
        """``(start, use_hint)`` for a warm start from ``solution``: its own buffer when
        it is a kernel result (no copy), else a new start buffer."""
        ev = solution.evaluation
        if solution.positions.shape != self._shapes["positions"]:
            raise ValueError(f"a warm start needs positions of shape "
                             f"{self._shapes['positions']}, got {solution.positions.shape}")
        if type(ev) is KernelEvaluation and ev._buf.shape[0] >= self._start_size:
            return ev._buf, solution.last_hessian is not None
        hint = solution.last_hessian
        if hint is not None:
            hint = _array(hint, self._shapes["hessian_hint"], "hessian_hint")
        return (self._kernel.start_buffer(solution.positions, solution.rotations, hint),
                hint is not None)

    def solution_from_buffer(self, row: FloatArray, has_hint: bool) -> Solution:
        """A warm start for :meth:`~wristctl.statics.model.WristModel.equilibrium` from
        one row of :meth:`solve_many`'s result buffers (its poses, evaluation and, when
        ``has_hint``, the Hessian it last factorised), without copying the row twice.

        Parameters
        ----------
        row : ndarray
            One row of the buffers :meth:`solve_many` returned (or of its start buffers).
        has_hint : bool
            Whether the row's ``last_hessian`` field holds a Hessian.
        """
        v = self._views
        row = np.ascontiguousarray(row)
        positions, rotations = _view(row, v["positions"]), _view(row, v["rotations"])
        ev = KernelEvaluation(self.geometry, 0.0, row, v, False)
        return Solution(positions, rotations, ev, 0, 0.0, 0.0,
                        _view(row, v["last_hessian"]) if has_hint else None)

    @property
    def _start_size(self) -> int:
        return self._views["last_hessian"][1]

    def fill_hessian(self, buf: FloatArray) -> None:
        """Compute the Hessian field of a result buffer of this solver in place
        (:func:`wristctl.statics.kernel.final_hessian`), from the evaluation it holds.

        Parameters
        ----------
        buf : ndarray
            A result buffer of :meth:`solve_prepared` (C-contiguous float64).
        """
        self._kernel.final_hessian(self.packed[0], self.packed[1], self.kc, buf)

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


#: Kernel entry points this process has already loaded (see _load_lazy_entry_points).
_LOADED: set[str] = set()


_announced = False


def _announce_compile() -> None:
    """Say on stderr, once per process, that the kernel compiles now (never a silent
    wait of many seconds)."""
    global _announced
    if _announced:
        return
    _announced = True
    kernel = import_kernel()  # the module itself: numba's dispatchers
    cold, folder = kernel_cache_is_cold(kernel)
    if cold:
        sys.stderr.write(
            "wristctl: compiling the statics kernel for this machine, once (15-30 s; "
            f"cached in {folder}, later runs load it in about a second)\n")
        sys.stderr.flush()


def _load_lazy_entry_points(solver: KernelSolver) -> None:
    """Load the kernel entry points a control loop reaches lazily, once per process.

    numba loads a function from its cache (0.02–0.4 s) or compiles it (seconds) at its
    first call.  ``condensed_stiffness`` and ``final_hessian`` are first called by a
    result's stiffness or stability, which can be inside a running loop (the
    controller's checks and predictor); a stall that long is stale feedback to the
    drives (the cross-process HIL cases saw it).  So they are loaded here, when a model
    is built, before any loop.  ``solve`` needs no help: building a model from its
    configuration solves it.  ``solve_batch`` is only used off-line (the calibration
    fit).
    """
    if "condensed_stiffness" in _LOADED:
        return
    kernel = solver._kernel
    n = 6 * solver.geometry.n_free
    kernel.condensed_stiffness(np.eye(n), solver.palm)
    solver.fill_hessian(np.zeros(solver._views["hessian"][1]))
    _LOADED.add("condensed_stiffness")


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
    solver : KernelSolver, optional
        The solver that made ``buf``: computes the Hessian into it on first access
        when ``has_hessian`` is False (without one, the reference's formula does).
    """

    __slots__ = ("_buf", "_has_H", "_solver", "_views")

    def __init__(self, geom: Geometry, energy: float, buf: FloatArray,
                 views: dict[str, tuple[int, int, tuple[int, ...]]],
                 has_hessian: bool, solver: KernelSolver | None = None) -> None:
        self._geom = geom
        self.energy = energy
        self._buf = buf
        self._views = views
        self._has_H = has_hessian
        self._solver = solver
        self._B = None
        self._H = None
        self.friction = None  # the kernel has no friction (a friction model solves on numpy)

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
        """Exact Hessian, shape (6·n_free, 6·n_free): the kernel's (computed into the
        buffer on first access), or the reference's formula for a buffer without a
        solver."""
        if not self._has_H:
            if self._solver is None:
                return Evaluation.hessian.fget(self)  # type: ignore[attr-defined]
            self._solver.fill_hessian(self._buf)
            self._has_H = True
        return _view(self._buf, self._views["hessian"])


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


_new = object.__new__


def _solution(positions: FloatArray, rotations: FloatArray, evaluation: Evaluation,
              iterations: int, residual_force_N: float, residual_moment_Nm: float,
              last_hessian: FloatArray | None) -> Solution:
    """``Solution(...)`` without the frozen dataclass's ``__init__`` (one
    ``object.__setattr__`` per field, ~0.5 µs a solve)."""
    sol = _new(Solution)
    sol.__dict__.update(positions=positions, rotations=rotations, evaluation=evaluation,
                        iterations=iterations, residual_force_N=residual_force_N,
                        residual_moment_Nm=residual_moment_Nm, last_hessian=last_hessian)
    return sol


class _DeferringKernel:
    """The kernel module with every function wrapped by
    :func:`wristctl.interrupts.deferring`: a Ctrl-C during a compiled call (or numba's
    loading or compiling of one) takes effect after it, as an interrupt, instead of
    leaving numba a result with an exception set (``SystemError``)."""

    def __init__(self, module: Any) -> None:
        self._module = module

    def __getattr__(self, name: str) -> Any:
        value = getattr(self._module, name)
        if callable(value):
            value = deferring(value)
        setattr(self, name, value)  # wrapped once
        return value


_DEFERRING: _DeferringKernel | None = None


def _kernel_module() -> Any:
    global _DEFERRING
    if _DEFERRING is None:
        _DEFERRING = _DeferringKernel(import_kernel())
    return _DEFERRING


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
_ZERO3 = np.zeros(3)
