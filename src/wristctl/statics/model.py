"""The wrist statics model: a thin class over the pure energy and solver functions."""

from __future__ import annotations

import dataclasses
import math
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristctl.config.wrist import WristConfig, load_wrist_config
from wristctl.errors import ConfigError, EquilibriumError
from wristctl.statics.backend import KernelSolver, solver_for
from wristctl.statics.contact import push_directions
from wristctl.statics.energy import Geometry, rest_length_sensitivity
from wristctl.statics.friction import friction_state
from wristctl.statics.rotations import (
    matrix_from_quaternion,
    quaternion_from_matrix,
    swing_twist,
)
from wristctl.statics.solver import Solution, SolverOptions

FloatArray = NDArray[np.float64]

_BISECTOR = np.array([1.0, 1.0, 0.0]) / np.sqrt(2.0)


class WristModel:
    """Forward statics of the tensegrity wrist.

    Build with :meth:`from_config`.  Units and frames: README *Conventions*.

    Parameters
    ----------
    config : WristConfig
        A validated configuration.
    """

    def __init__(self, config: WristConfig) -> None:
        self.config = config
        self.geometry = Geometry.from_config(config)
        # The compiled kernel, or the numpy reference under WRISTCTL_STATICS=numpy
        # (statics/backend.py): the same arguments, solutions and exceptions.
        self._solve = solver_for(self.geometry)
        self.options = SolverOptions(
            force_tolerance_N=config.solver.force_tolerance_N,
            moment_tolerance_Nm=config.solver.moment_tolerance_Nm,
            max_iterations=config.solver.max_iterations,
        )
        self.tendon_names: tuple[str, ...] = tuple(
            self.geometry.element_names[i] for i in self.geometry.tendons
        )
        self.neutral_rest_lengths: FloatArray = self.geometry.rest_length[self.geometry.tendons]
        self.default_gravity: FloatArray = np.array(config.gravity_m_s2)
        bodies = config.free_bodies
        self._assembly_positions = np.array([b.assembly_position_m for b in bodies])
        self._assembly_rotations = np.array(
            [matrix_from_quaternion(b.assembly_quaternion_wxyz) for b in bodies]
        )
        self._tendon_ends: tuple[Any, ...] | None = None
        self._kernel: KernelSolver | None = (
            self._solve if isinstance(self._solve, KernelSolver) else None)
        if self._kernel is not None:
            self._assembly_start = self._kernel._kernel.start_buffer(self._assembly_positions,
                                                self._assembly_rotations, None)

    @property
    def kernel(self) -> KernelSolver | None:
        """The compiled kernel's solver of this model (batched solves), or None on the
        numpy backend."""
        return self._kernel

    @property
    def assembly_start(self) -> FloatArray:
        """The kernel's start buffer of the assembly pose: a cold start for
        :meth:`~wristctl.statics.backend.KernelSolver.solve_many` (kernel backend only).

        Raises
        ------
        AttributeError
            On the numpy backend, which has no start buffers.
        """
        return self._assembly_start

    @classmethod
    def from_config(
        cls, path: str | Path | None = None, overlays: tuple[str | Path, ...] = ()
    ) -> WristModel:
        """Load a configuration (built-in when ``path`` is None) and check it.

        Raises
        ------
        ConfigError
            The file is invalid, or the mechanism has no stable, self-stressed
            equilibrium at neutral (all tendons at their configured rest length and in
            tension, default gravity).
        """
        return cls.from_wrist_config(load_wrist_config(path, overlays))

    @classmethod
    def from_wrist_config(cls, config: WristConfig) -> WristModel:
        """Build from an already-loaded configuration, checking neutral stability."""
        model = cls(config)
        try:
            # The stationary point at neutral itself: a toppling (saddle) neutral is
            # rejected, not replaced by the toppled minimum.
            neutral = model._equilibrium(escape_saddles=False)
        except EquilibriumError as exc:
            raise ConfigError(
                config.source, "elements",
                f"the mechanism has no equilibrium at neutral ({exc}); check node "
                "coordinates, rest lengths and stiffnesses",
            ) from exc
        if not neutral.stable:
            raise ConfigError(
                config.source, "elements",
                "the equilibrium at neutral is not stable (smallest Hessian eigenvalue "
                f"{neutral.min_hessian_eigenvalue:.3e}); a tensegrity needs Δh > 0 at every "
                "outer node and springs in tension",
            )
        tensions = zip(model.tendon_names, neutral.tendon_tensions, strict=True)
        slack = [n for n, t in tensions if t <= 0.0]
        if slack:
            raise ConfigError(
                config.source, "elements",
                f"tendon(s) {slack} are slack at neutral, so the joint is not a self-stressed "
                "tensegrity (the carpal must reach past both node planes, Δh > 0, and the "
                "springs must be stretched)",
            )
        model.neutral = neutral
        return model

    def equilibrium(
        self,
        rest_lengths: ArrayLike | None = None,
        gravity: ArrayLike | None = None,
        wrench: ArrayLike | None = None,
        start: EquilibriumResult | Solution | None = None,
    ) -> EquilibriumResult:
        """Solve the forward statics.

        Parameters
        ----------
        rest_lengths : array_like, shape (n_tendons,), optional
            Tendon rest lengths [m] in configuration order (q1..q4); neutral when None.
        gravity : array_like, shape (3,), optional
            [m/s²] in the world frame; the configuration's when None.
        wrench : array_like, shape (6,), optional
            ``(Fx, Fy, Fz, Tx, Ty, Tz)`` at the palm frame origin [N, N·m], world frame.
        start : EquilibriumResult or Solution, optional
            Warm start (a result, or a solver :class:`~wristctl.statics.solver.Solution`
            such as a row of a batch); the assembly pose when None.  With contact
            friction (``contact.friction_coefficient`` > 0) it is also the friction's
            history: each contact loaded at ``start`` sticks to its anchor there (its
            point, or the anchor ``start`` itself carried), with ``start``'s normal
            force (:mod:`wristctl.statics.friction`); a cold start has no friction.

        Returns
        -------
        EquilibriumResult

        Raises
        ------
        ValueError
            Arguments of the wrong shape, non-finite, or negative rest lengths.  A
            rest length of 0 is a cable of force ``k·L`` (the paper's cone drives q1
            to 0); how short a tendon may get is a limit of the controller and the
            inverse kinematics (``limits.min_remaining_tendon_length_m``), not of the
            model.
        EquilibriumError
            The solver did not converge (the message states residuals and inputs).
        """
        return self._equilibrium(rest_lengths, gravity, wrench, start)

    def _equilibrium(
        self,
        rest_lengths: ArrayLike | None = None,
        gravity: ArrayLike | None = None,
        wrench: ArrayLike | None = None,
        start: EquilibriumResult | Solution | None = None,
        escape_saddles: bool = True,
    ) -> EquilibriumResult:
        """:meth:`equilibrium` with the solver's saddle escape selectable."""
        if rest_lengths is None:
            u = self.neutral_rest_lengths
        else:
            u = _vector(rest_lengths, len(self.tendon_names), "rest_lengths", nonnegative=True)
        g = self.default_gravity if gravity is None else _vector(gravity, 3, "gravity")
        if wrench is None:
            w, force, torque = np.zeros(6), _ZERO3, _ZERO3
        else:
            w = _vector(wrench, 6, "wrench")
            force, torque = w[:3], w[3:]
        rest = self.geometry.rest_length.copy()
        rest[self.geometry.tendons] = u
        # Only a cold start's saddle is an artefact of the assembly guess; a warm start
        # follows a branch, and its loss of stability is news for the caller (the
        # inverse kinematics' stability constraint).
        escape = escape_saddles and start is None
        begin = start.solution if isinstance(start, EquilibriumResult) else start
        try:
            kernel = self._kernel
            if kernel is not None:
                # The compiled kernel's unchecked entry: the arrays here are already
                # float64 and C-contiguous, and a warm start passes its buffer as is.
                if begin is None:
                    buf, use_hint = self._assembly_start, False
                else:
                    buf, use_hint = kernel.start_of(begin)
                sol = kernel.solve_prepared(
                    rest, _contiguous(g), _contiguous(force), _contiguous(torque), buf,
                    use_hint, self.options, escape,
                    None if begin is None else begin.last_hessian)
            else:
                r0, R0, hint = ((self._assembly_positions, self._assembly_rotations, None)
                                if begin is None else
                                (begin.positions, begin.rotations, begin.last_hessian))
                cs = self.geometry.contacts
                history = {}  # a friction model's inputs from its start (numpy only)
                if begin is not None and cs.friction_coefficient > 0.0:
                    ev0 = begin.evaluation
                    history["friction"] = friction_state(
                        cs, begin.rotations, ev0.contact, ev0.contact_forces, ev0.friction)
                sol = self._solve(self.geometry, rest, g, force, torque, r0, R0,
                                  self.options, hint, escape_saddles=escape, **history)
        except EquilibriumError as exc:
            sol = None
            if start is None and escape_saddles and not self._in_continuation:
                sol = self._continuation(u, g, w)
            if sol is None:
                raise EquilibriumError(
                    f"{exc}; inputs: rest lengths {np.round(u * 1e3, 6).tolist()} mm, gravity "
                    f"{g.tolist()} m/s², wrench {w.tolist()}"
                    + ("" if start is not None else "; continuation from neutral also failed")
                ) from exc
        return EquilibriumResult(self, sol, rest, g, w)

    _in_continuation = False

    def _tendon_gradient_sensitivity(self, ev: Any) -> FloatArray:
        """:func:`~wristctl.statics.energy.rest_length_sensitivity` from the tendons'
        lever arms alone, shape (6·n_free, n_tendons) [N/m, N·m/m].

        ``∂g/∂L0_e = −B_eᵀ k_e u_e`` with ``d_e = end_b − end_a``: ``+k u`` on the
        translation and ``+a_a × k u`` on the rotation of end a's body, ``−k u`` and
        ``−a_b × k u`` on end b's (ends on the fixed body drop out).  The same terms
        as the reference without building every element's (3, 6·n_free) Jacobian
        (equal to rounding: the reference sums its zeros too).
        """
        geom = self.geometry
        if self._tendon_ends is None:
            t, E = geom.tendons, geom.n_elements
            a, b = geom.end_body[t], geom.end_body[E + t]
            self._tendon_ends = (np.concatenate([t, E + t]), a, b, np.arange(t.size),
                                 bool(np.any(a == b)))
        ends, a, b, cols, same_body = self._tendon_ends
        if same_body:  # both ends of a tendon on one body: the reference sums them
            return rest_length_sensitivity(geom, ev)
        t = geom.tendons
        ku = ev.active_stiffness[t, None] * ev.directions[t]  # (n_t, 3)
        arm = ev._arms[ends]  # (2 n_t, 3): end a's arms, then end b's
        k2 = np.concatenate([ku, -ku])
        cross = arm[:, _CYC1] * k2[:, _CYC2] - arm[:, _CYC2] * k2[:, _CYC1]
        n = t.size
        out = np.zeros((geom.n_free + 1, 6, n))  # row n_free: the fixed body's ends
        out[a, :3, cols] = ku
        out[b, :3, cols] = -ku
        out[a, 3:, cols] = cross[:n]
        out[b, 3:, cols] = cross[n:]
        return out[:-1].reshape(-1, n)

    def _continuation(self, u: FloatArray, g: FloatArray, w: FloatArray) -> Any:
        """Cold-start fallback: walk from the neutral equilibrium to the inputs.

        Newton from the assembly pose converges in a few iterations for the default
        mechanism, but with very stiff tendons (1e6–1e7 N/m), soft springs or large
        loads the stress tool (``tools/stress_statics.py``) found cold starts that need
        60–200 iterations: the straight steps crawl along the curved manifold of the
        stiff tendons.  When the cold solve fails, the rest lengths, gravity and wrench
        move linearly from neutral (configured rest lengths, default gravity, no
        wrench) to the inputs in adaptive steps, each a warm-started solve (a failed
        step is halved, down to 1/1024).  The returned solution's ``iterations`` is the
        total over all steps, failed attempts counted at ``max_iterations``.  Returns
        None when the walk does not get through.
        """
        geom = self.geometry
        rest0 = geom.rest_length.copy()
        u0 = self.neutral_rest_lengths
        g0 = self.default_gravity
        self._in_continuation = True
        try:
            try:
                sol = self._solve(geom, rest0, g0, np.zeros(3), np.zeros(3),
                                        self._assembly_positions, self._assembly_rotations,
                                        self.options)
            except EquilibriumError:
                return None
            total, t, h = sol.iterations, 0.0, 0.25
            while t < 1.0:
                s = min(1.0, t + h)
                rest = rest0.copy()
                rest[geom.tendons] = u0 + s * (u - u0)
                ws = s * w
                try:
                    nxt = self._solve(geom, rest, g0 + s * (g - g0), ws[:3], ws[3:],
                                            sol.positions, sol.rotations, self.options,
                                            sol.last_hessian)
                except EquilibriumError:
                    total += self.options.max_iterations
                    h *= 0.5
                    if h < 1.0 / 1024.0:
                        return None
                    continue
                total += nxt.iterations
                sol, t, h = nxt, s, min(0.5, 1.5 * h)
            return dataclasses.replace(sol, iterations=total)
        finally:
            self._in_continuation = False


class EquilibriumResult:
    """A converged equilibrium and what follows from it.

    Derived quantities (eigenvalues, condensed stiffness, sensitivities) are computed
    on first access only, so a caller that needs just the pose pays for the pose.
    """

    converged = True  # a result exists only for a converged solve

    def __init__(self, model: WristModel, solution: Any, rest: FloatArray,
                 gravity: FloatArray, wrench: FloatArray) -> None:
        self.model = model
        self._sol = solution
        self.rest_length_all = rest
        self.gravity = gravity
        self.wrench = wrench
        self.positions: FloatArray = solution.positions
        self.rotations: FloatArray = solution.rotations
        self.iterations: int = solution.iterations
        self.residual_force_N: float = solution.residual_force_N
        self.residual_moment_Nm: float = solution.residual_moment_Nm

    @property
    def solution(self) -> Solution:
        """The solver's result (poses, evaluation, last Hessian): what a warm start of
        :meth:`WristModel.equilibrium` reads, and what a batch of the compiled kernel
        gives as one row (:meth:`~wristctl.statics.backend.KernelSolver.solution_from_buffer`)."""
        return self._sol

    # -- poses ---------------------------------------------------------------
    def _index(self, body: str) -> int:
        return self.model.geometry.free_bodies.index(body)

    def position(self, body: str = "palm") -> FloatArray:
        """Origin of a free body's frame in the world [m]."""
        return self.positions[self._index(body)].copy()

    def quaternion(self, body: str = "palm") -> FloatArray:
        """Orientation of a free body, unit ``(w, x, y, z)`` with ``w ≥ 0``."""
        return quaternion_from_matrix(self.rotations[self._index(body)])

    @property
    def palm_position(self) -> FloatArray:
        """Palm frame origin [m]."""
        return self.position("palm")

    @property
    def palm_quaternion(self) -> FloatArray:
        """Palm orientation ``(w, x, y, z)``."""
        return self.quaternion("palm")

    @cached_property
    def palm_tilt_twist(self) -> tuple[FloatArray, float]:
        """Palm tilt rotation vector ``(rx, ry)`` [rad] and twist about z [rad]."""
        return swing_twist(self.palm_quaternion)

    # -- elements ------------------------------------------------------------
    @property
    def lengths(self) -> FloatArray:
        """Length of every element [m]."""
        return self._sol.evaluation.lengths

    @property
    def tensions(self) -> FloatArray:
        """Tension of every element [N] (≥ 0 for tension-only elements)."""
        return self._sol.evaluation.tensions

    @property
    def slack(self) -> NDArray[np.bool_]:
        """True for tension-only elements that are slack."""
        ev = self._sol.evaluation
        return (ev.stretch <= 0.0) & self.model.geometry.tension_only

    @property
    def tendon_lengths(self) -> FloatArray:
        """Lengths of the tendons q1..q4 [m]."""
        return self.lengths[self.model.geometry.tendons]

    @property
    def tendon_tensions(self) -> FloatArray:
        """Tensions of the tendons q1..q4 [N]."""
        return self.tensions[self.model.geometry.tendons]

    @property
    def tendon_rest_lengths(self) -> FloatArray:
        """Rest lengths of the tendons q1..q4 [m] (the input)."""
        return self.rest_length_all[self.model.geometry.tendons]

    @property
    def capped(self) -> NDArray[np.bool_]:
        """True for the tendons q1..q4 held at their tension cap (``max_tension_N``):
        the drive pays out, the tendon is a constant force; all False without caps."""
        geom = self.model.geometry
        t = geom.tendons
        ev = self._sol.evaluation
        return (ev.stretch[t] > 0.0) & (ev.active_stiffness[t] == 0.0) & geom.tension_only[t]

    @property
    def paid_out_rest_lengths(self) -> FloatArray:
        """Rest lengths of the tendons q1..q4 after the drive paid out [m]: the input
        where a tendon is below its cap, ``L − T_max/k`` (longer than the input) where
        it is capped, so ``k (L − L0) = T_max``."""
        geom = self.model.geometry
        t = geom.tendons
        capped = self.capped
        out = self.rest_length_all[t].copy()
        out[capped] = (self.lengths[t][capped]
                       - geom.max_tension[t][capped] / geom.stiffness[t][capped])
        return out

    # -- contact -------------------------------------------------------------
    @property
    def contact_forces(self) -> FloatArray:
        """Force of every body contact point [N] (0 where open), shape (C,)."""
        return self._sol.evaluation.contact_forces

    @property
    def contact_gaps(self) -> FloatArray:
        """Signed gap of every body contact point [m] (negative: penalty penetration)."""
        return self._sol.evaluation.contact.gap

    @property
    def active_contacts(self) -> tuple[str, ...]:
        """Names of the contact pairs that carry load (``"palm-forearm"``, …)."""
        cs = self.model.geometry.contacts
        pairs = np.unique(cs.pair[self.contact_forces > 0.0])
        return tuple(cs.pair_names[i] for i in pairs)

    def contact_pair_forces(self) -> dict[str, float]:
        """Total normal force per contact pair [N] (every pair, 0 when open)."""
        cs = self.model.geometry.contacts
        totals = np.bincount(cs.pair, weights=self.contact_forces,
                             minlength=len(cs.pair_names))
        return {name: float(totals[i]) for i, name in enumerate(cs.pair_names)}

    def contact_points_world(self) -> FloatArray:
        """World position of every contact point [m], shape (C, 3)."""
        ck = self._sol.evaluation.contact
        cs = self.model.geometry.contacts
        r = np.zeros((self.positions.shape[0] + 1, 3))
        r[:-1] = self.positions
        return r[cs.point_body] + ck.lever

    # -- stability and stiffness --------------------------------------------
    @property
    def hessian(self) -> FloatArray:
        """Exact Hessian of the energy in re-centred coordinates, (6·n_free, 6·n_free)."""
        return self._sol.evaluation.hessian

    @cached_property
    def min_hessian_eigenvalue(self) -> float:
        """Smallest eigenvalue of the Hessian (mixed N/m and N·m/rad units)."""
        return float(self._eigenvalues[0])

    @cached_property
    def _eigenvalues(self) -> FloatArray:
        return np.linalg.eigvalsh(self.hessian)

    @cached_property
    def stable(self) -> bool:
        """True when the Hessian is positive definite (a strict local minimum).

        Active contacts are part of the energy (their penalty terms), so a state that
        rests on a contact is judged with the contact's stiffness in the Hessian.
        """
        lam = self._eigenvalues
        return bool(lam[0] > 1e-9 * max(abs(lam[-1]), 1.0))

    @cached_property
    def palm_stiffness_matrix(self) -> FloatArray:
        """Condensed 6×6 stiffness of the palm (other free bodies eliminated).

        Rows/columns ``(x, y, z, φx, φy, φz)`` at the palm frame origin, world axes:
        N/m, N/rad, N·m/rad.  Schur complement of the Hessian (active contacts
        included: a palm resting on the forearm is stiff against pressing on).
        """
        H = self.hessian
        p = self.model.geometry.palm
        if isinstance(self.model._solve, KernelSolver):
            return self.model._solve.condensed_stiffness(H)
        idx_p = np.arange(6 * p, 6 * p + 6)
        idx_o = np.setdiff1d(np.arange(H.shape[0]), idx_p)
        Hpp = H[np.ix_(idx_p, idx_p)]
        if idx_o.size == 0:
            return Hpp
        Hpo = H[np.ix_(idx_p, idx_o)]
        Hoo = H[np.ix_(idx_o, idx_o)]
        K = Hpp - Hpo @ np.linalg.solve(Hoo, Hpo.T)
        return 0.5 * (K + K.T)

    @cached_property
    def _hessian_inverse(self) -> FloatArray:
        """``H⁻¹`` (mixed m/N, rad/(N·m) units): one LU factorisation of the Hessian,
        shared by :attr:`radial_stiffness` and :meth:`palm_rotation_sensitivity`
        (``np.linalg.inv``: scipy's ``getrf``/``getri`` save 3 µs a call on the 12 × 12
        Hessian, and importing ``scipy.linalg`` for them costs 0.2–0.3 s of every
        command's start, for a hundred calls in a cached run, a few thousand (milliseconds)
        in a limit search); a singular Hessian raises
        ``np.linalg.LinAlgError``."""
        return np.linalg.inv(self.hessian)

    @cached_property
    def _compliance(self) -> FloatArray:
        """Translational compliance of the palm origin [m/N], the palm free to rotate and
        the other bodies free: the palm's block of ``H⁻¹`` (the inverse of the Schur
        complement :attr:`palm_stiffness_matrix` is the block of the inverse), so no
        condensation and no second inverse; the inverse is shared with
        :meth:`palm_rotation_sensitivity`."""
        i = 6 * self.model.geometry.palm
        return self._hessian_inverse[i:i + 3, i:i + 3]

    def directional_stiffness(self, direction: ArrayLike) -> float:
        """Stiffness [N/m] against a force at the palm origin along ``direction``.

        The palm is free to rotate under the load (the paper's loading method):
        ``1 / (nᵀ C n)`` with ``C`` the translational block of the compliance.
        """
        n = _vector(direction, 3, "direction")
        n = n / np.linalg.norm(n)
        return float(1.0 / (n @ self._compliance @ n))

    @cached_property
    def radial_stiffness(self) -> float:
        """Radial stiffness at the palm origin [N/m]: the mean of the stiffnesses along
        x, y and the bisector ``(1, 1, 0)/√2``.

        Only the lateral 2 × 2 block ``(cxx, cxy; cxy, cyy)`` of the compliance enters:
        ``nᵀ C n`` along the bisector is ``(cxx + cyy)/2 + cxy``.
        """
        rows = self._compliance.tolist()
        cxx, cyy = rows[0][0], rows[1][1]
        cxy = 0.5 * (rows[0][1] + rows[1][0])
        return (1.0 / cxx + 1.0 / cyy + 1.0 / (0.5 * (cxx + cyy) + cxy)) / 3.0

    # -- sensitivities -------------------------------------------------------
    @cached_property
    def state_sensitivity(self) -> FloatArray:
        """``dq/du = −H⁻¹ ∂g/∂u``: state increments per tendon rest length.

        Returns
        -------
        ndarray, shape (6·n_free, n_tendons)
            Per free body translation [m/m] and rotation [rad/m] increments (world
            frame) per metre of tendon rest length.
        """
        dg = rest_length_sensitivity(self.model.geometry, self._sol.evaluation)
        return -np.linalg.solve(self.hessian, dg)

    def palm_rotation_sensitivity(self) -> FloatArray:
        """The palm's rotation rows of :attr:`state_sensitivity`, from ``H⁻¹``.

        Returns
        -------
        ndarray, shape (3, n_tendons)
            Palm rotation increments [rad/m] (world frame) per metre of tendon rest
            length; equal to ``state_sensitivity[6·palm + 3 : 6·palm + 6]`` to
            rounding (the inverse is :attr:`radial_stiffness`'s, so a
            state whose stiffness is known costs one matrix product more).
        """
        geom = self.model.geometry
        i = 6 * geom.palm + 3
        return -(self._hessian_inverse[i:i + 3]
                 @ self.model._tendon_gradient_sensitivity(self._sol.evaluation))

    @cached_property
    def tendon_length_sensitivity(self) -> FloatArray:
        """``dL/du``: tendon lengths per tendon rest length, shape (n_t, n_t) [m/m]."""
        geom = self.model.geometry
        ev = self._sol.evaluation
        t = geom.tendons
        return np.einsum("ei,eij,jk->ek", ev.directions[t], ev.B[t], self.state_sensitivity)

    @cached_property
    def tendon_tension_sensitivity(self) -> FloatArray:
        """``dT/du``: tendon tensions per tendon rest length, shape (n_t, n_t) [N/m].

        ``T = k (L − L0)`` while taut, so ``dT/du = k (dL/du − I)``; zero rows for
        slack tendons and for tendons at their tension cap (a constant force).
        """
        k = self._sol.evaluation.active_stiffness[self.model.geometry.tendons]
        n = k.size
        return k[:, None] * (self.tendon_length_sensitivity - np.eye(n))

    # -- output --------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        """The ``wristctl statics --json`` document (SI units, README Conventions)."""
        m = self.model
        geom = m.geometry
        ev = self._sol.evaluation
        E = geom.n_elements
        K = self.palm_stiffness_matrix
        c = self._compliance
        body_of_end = [
            geom.free_bodies[b] if b < geom.n_free else geom.fixed_body for b in geom.end_body
        ]
        bodies: dict[str, Any] = {}
        for spec in m.config.bodies:
            if spec.fixed:
                com = np.asarray(spec.com_m, dtype=float)
            else:
                i = self._index(spec.name)
                com = self.positions[i] + self.rotations[i] @ np.asarray(spec.com_m)
            bodies[spec.name] = {"mass_kg": spec.mass_kg, "com_world_m": com.tolist()}
        doc: dict[str, Any] = {
            "converged": True,
            "iterations": self.iterations,
            "residual_force_N": self.residual_force_N,
            "residual_moment_Nm": self.residual_moment_Nm,
            "min_hessian_eigenvalue": self.min_hessian_eigenvalue,
            "stable": self.stable,
        }
        for name in geom.free_bodies:
            doc[name] = {
                "position_m": self.position(name).tolist(),
                "quaternion_wxyz": self.quaternion(name).tolist(),
            }
        doc["bodies"] = bodies
        doc["gravity_m_s2"] = self.gravity.tolist()
        doc["wrench"] = {
            "force_N": self.wrench[:3].tolist(),
            "torque_Nm": self.wrench[3:].tolist(),
            "point_world_m": self.palm_position.tolist(),
        }
        slack = self.slack
        doc["elements"] = [
            {
                "name": geom.element_names[e],
                "kind": geom.element_kinds[e],
                "bodies": [body_of_end[e], body_of_end[E + e]],
                "endpoints_world_m": [ev.ends_world[e].tolist(), ev.ends_world[E + e].tolist()],
                "length_m": float(ev.lengths[e]),
                "rest_length_m": float(self.rest_length_all[e]),
                "stiffness_N_per_m": float(geom.stiffness[e]),
                "tension_N": float(ev.tensions[e]),
                "slack": bool(slack[e]),
            }
            for e in range(E)
        ]
        # Only a capped mechanism's document names caps (the default's is unchanged).
        paid = self.paid_out_rest_lengths
        capped = self.capped
        for j, e in enumerate(geom.tendons.tolist()):
            if math.isfinite(geom.max_tension[e]):
                doc["elements"][e].update(max_tension_N=float(geom.max_tension[e]),
                                          capped=bool(capped[j]),
                                          paid_out_rest_length_m=float(paid[j]))
        cs = geom.contacts
        points = self.contact_points_world()
        push = push_directions(cs, ev.contact)
        body_name = (*geom.free_bodies, geom.fixed_body)
        doc["contacts"] = {
            "penalty_stiffness_N_per_m": cs.stiffness,
            "shapes": _contact_shapes(self.model.config.contact),
            "active": list(self.active_contacts),
            "pair_force_N": self.contact_pair_forces(),
            "points": [
                {"pair": cs.pair_names[cs.pair[c]],
                 "point_body": body_name[cs.point_body[c]],
                 "plane_body": body_name[cs.plane_body[c]],
                 "point_world_m": points[c].tolist(),
                 "normal_world": push[c].tolist(),
                 "force_N": float(self.contact_forces[c])}
                for c in np.flatnonzero(self.contact_forces > 0.0)
            ],
        }
        doc["stiffness"] = {
            "matrix_6x6": K.tolist(),
            "axial_N_per_m": 1.0 / float(c[2, 2]),
            "radial_x_N_per_m": 1.0 / float(c[0, 0]),
            "radial_y_N_per_m": 1.0 / float(c[1, 1]),
            "radial_diag_N_per_m": float(1.0 / (_BISECTOR @ c @ _BISECTOR)),
        }
        return doc


def _vector(value: ArrayLike, n: int, name: str, nonnegative: bool = False) -> FloatArray:
    """``value`` as a finite float array of shape ``(n,)`` (a scalar loop: numpy's
    ``isfinite``/``all`` on 3–6 numbers cost more than the statics front end's
    remaining work); with ``nonnegative`` also ``>= 0`` (tendon rest lengths [m])."""
    a = value if type(value) is np.ndarray and value.dtype == _F64 else np.asarray(
        value, dtype=float)
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {a.shape}")
    values = a.tolist()
    for x in values:
        if not math.isfinite(x):
            raise ValueError(f"{name} must be finite, got {values}")
    if nonnegative and min(values) < 0.0:
        raise ValueError(f"tendon rest lengths must be >= 0 m, got {values}")
    return a


def _contiguous(a: FloatArray) -> FloatArray:
    """``a`` itself when C-contiguous and writable (the kernel's one type signature:
    numba types a read-only or strided array differently), else a copy."""
    f = a.flags
    return a if f.c_contiguous and f.writeable else np.array(a, order="C")


_F64 = np.dtype(np.float64)
# Cyclic component orders of a cross product: (a × b)_i = a_{i+1} b_{i+2} − a_{i+2} b_{i+1}.
_CYC1 = np.array([1, 2, 0])
_CYC2 = np.array([2, 0, 1])
# Shared zero force and torque of an unloaded solve (never written: the solvers
# copy their inputs).
_ZERO3 = np.zeros(3)


def _contact_shapes(spec: Any) -> dict[str, Any] | None:
    """The body shapes the contacts were built from and how their outlines are sampled
    (``statics --json``), so that a result can be checked on its own; None without a
    contact model."""
    if spec is None:
        return None
    round_ = spec.section == "round"
    return {
        "section": spec.section,
        "outline_sampling": (f"{spec.rim_points} points on each round outline" if round_
                             else "the 4 corners of each square outline"),
        "rim_points": spec.rim_points if round_ else 4,
        "faces": "infinite planes" if spec.face_band_m is None else
                 f"finite, faded over the outer {spec.face_band_m} m of the radius",
        # Only a model with friction names it (the default's document is unchanged).
        **({"friction_coefficient": spec.friction_coefficient,
            "friction_slip_m": spec.friction_slip_m} if spec.friction_coefficient else {}),
        "plates": [{"body": pl.body, "width_m": pl.width_m, "thickness_m": pl.thickness_m,
                    "node_inset_m": pl.node_inset_m, "inner_face_z_m": pl.inner_face_z_m,
                    "outer_face_z_m": pl.outer_face_z_m,
                    **({} if round_ else {"corner_angle_deg": pl.corner_angle_deg}),
                    # Only a plate with a through-opening names it (no pocket bottom).
                    **({"opening_diameter_m": pl.opening_diameter_m}
                       if pl.opening_diameter_m else {})}
                   for pl in spec.plates],
        "carpal": {"body": spec.carpal.body, "width_m": spec.carpal.width_m,
                   "height_m": spec.carpal.height_m,
                   **({} if round_ else {"corner_angle_deg": spec.carpal.corner_angle_deg})},
    }
