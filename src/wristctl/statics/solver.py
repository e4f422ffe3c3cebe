"""Newton's method for the forward equilibrium (minimum of the total potential energy).

Each iteration linearises in re-centred coordinates (translation and world-frame
rotation increments of every free body, see :mod:`wristctl.statics.energy`), solves
the Newton system (LU, ``np.linalg.solve``), regularising the Hessian when the step is
not a descent direction, caps the step, and line-searches on the energy.  Converged
means, on every free body, ‖force residual‖∞ ≤ tol_f and ‖moment residual‖∞ ≤ tol_m.

This is the reference implementation; :mod:`wristctl.statics.kernel` is the same
iteration compiled.  What the stress tool found in earlier versions of this solver,
and why the activation step, the exact residual Jacobian, the saddle escape and the
continuation fallback exist, is in ``docs/stress.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wristctl.errors import EquilibriumError
from wristctl.statics.contact import face_weights
from wristctl.statics.energy import Evaluation, Geometry, evaluate
from wristctl.statics.friction import FrictionState
from wristctl.statics.rotations import cross_rows, small_rotation_matrix

FloatArray = NDArray[np.float64]

# Step caps keep a cold start from jumping through the mechanism; near a solution
# Newton steps are orders of magnitude smaller and never touch them.
MAX_TRANSLATION_STEP_M = 0.005
MAX_ROTATION_STEP_RAD = 0.25
_ARMIJO = 1e-4
_MAX_BACKTRACKS = 40
_MAX_ACTIVATION_ROUNDS = 4
_MAX_SADDLE_ESCAPES = 3


@dataclass(frozen=True)
class SolverOptions:
    """Tolerances and limits of :func:`solve_equilibrium`."""

    force_tolerance_N: float = 1e-9
    moment_tolerance_Nm: float = 1e-10
    max_iterations: int = 60


@dataclass(frozen=True, eq=False)
class Solution:
    """A converged state with its final evaluation."""

    positions: FloatArray
    rotations: FloatArray
    evaluation: Evaluation
    iterations: int
    residual_force_N: float
    residual_moment_Nm: float
    last_hessian: FloatArray | None
    """The Hessian of the last Newton step (one iterate before the solution), kept
    as the first-step Hessian of a warm start from this solution."""


#: The energy's rounding floor per joule of energy: an Armijo test below it compares
#: rounding errors.
_NOISE = 64.0 * float(np.finfo(float).eps)


def residuals(gradient: FloatArray) -> tuple[float, float]:
    """Largest force [N] and moment [N·m] residual component over all free bodies."""
    worst = np.abs(gradient.reshape(-1, 2, 3)).max(axis=(0, 2))
    return float(worst[0]), float(worst[1])


def solve_equilibrium(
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
    friction: FrictionState | None = None,
) -> Solution:
    """Find the stable equilibrium nearest (downhill of) the start state.

    Parameters
    ----------
    geom : Geometry
    rest_length : ndarray, shape (E,)
        Rest length of every element [m].
    gravity : ndarray, shape (3,)  [m/s²]
    force, torque : ndarray, shape (3,)
        External wrench at the palm frame origin [N], [N·m].
    positions, rotations : ndarray, shapes (n_free, 3) and (n_free, 3, 3)
        Start state (not modified).
    options : SolverOptions
    hessian_hint : ndarray, optional
        Hessian to use for the first Newton step instead of evaluating it, typically
        :attr:`Solution.last_hessian` of the warm start.  A stale hint only costs
        accuracy of that one step: the line search guards it and later steps use the
        exact Hessian.
    escape_saddles : bool
        Leave a converged point whose Hessian has a negative eigenvalue along that
        eigenvector (:func:`_escape_saddle`).  False keeps the first stationary point:
        :class:`~wristctl.statics.model.WristModel` escapes on cold starts only (a
        warm start follows a branch whose loss of stability the caller must see, and
        the configuration check asks whether the assembly neutral itself is stable).
    friction : FrictionState, optional
        The contacts' lagged friction (:mod:`wristctl.statics.friction`): anchors,
        bases and sliding forces frozen for this solve, so it stays a minimisation.
        None: none (not even its arithmetic).

    Returns
    -------
    Solution

    Raises
    ------
    EquilibriumError
        No convergence within ``options.max_iterations``, a line search that cannot
        decrease the energy, or a non-finite state; the message states the residuals.
    """
    r = np.array(positions, dtype=float)
    R = np.array(rotations, dtype=float)
    nb = geom.n_free
    ev = evaluate(geom, r, R, rest_length, gravity, force, torque, friction=friction)
    tol_f, tol_m = options.force_tolerance_N, options.moment_tolerance_Nm
    palm_rot = slice(6 * geom.palm + 3, 6 * geom.palm + 6)
    H = hessian_hint
    escapes = 0
    for iteration in range(options.max_iterations + 1):
        res_f, res_m = residuals(ev.gradient)
        if not (math.isfinite(res_f) and math.isfinite(res_m)):
            raise EquilibriumError(f"non-finite residual after {iteration} iterations")
        if res_f <= tol_f and res_m <= tol_m:
            escaped = None
            if escape_saddles and _negative_curvature(ev.hessian) is not None:
                if escapes >= _MAX_SADDLE_ESCAPES or iteration >= options.max_iterations:
                    raise EquilibriumError(
                        f"converged to a saddle point after {iteration} iterations and "
                        f"{escapes} escape(s): no iterations left to leave it"
                    )
                escaped = _escape_saddle(geom, r, R, ev, rest_length, gravity, force, torque,
                                         friction)
            if escaped is None:
                return Solution(r, R, ev, iteration, res_f, res_m, H)
            escapes += 1
            r, R, ev = escaped
            continue
        if iteration == options.max_iterations:
            break
        H = ev.hessian if iteration > 0 or hessian_hint is None else hessian_hint
        J = _residual_jacobian(H, ev.gradient, torque, geom)
        step = _newton_step(J, H, ev.gradient)
        step = _activation_step(geom, ev, J, step)
        step = _cap(step, nb)
        slope = float(np.dot(ev.gradient, step))
        # Energy noise floor: below it an Armijo test compares rounding errors.
        noise = _NOISE * (abs(ev.energy) + 1e-3)
        alpha = 1.0
        accepted = False
        for _ in range(_MAX_BACKTRACKS):
            r_t, R_t = _apply(r, R, alpha * step, nb)
            torque_work = alpha * float(np.dot(torque, step[palm_rot]))
            full = alpha == 1.0
            ev_t = evaluate(geom, r_t, R_t, rest_length, gravity, force, torque, gradient=full,
                            friction=friction)
            decrease = ev_t.energy - torque_work - ev.energy
            if decrease <= _ARMIJO * alpha * slope + noise:
                accepted = True
                break
            # At the energy's noise floor, trust Newton when it reduces the residual.
            if (full and abs(decrease) <= 1e3 * noise
                    and np.linalg.norm(ev_t.gradient) < np.linalg.norm(ev.gradient)):
                accepted = True
                break
            alpha *= 0.5
        if not accepted:
            raise EquilibriumError(
                f"line search failed at iteration {iteration}: residual force {res_f:.3e} N, "
                f"moment {res_m:.3e} N·m (the energy does not decrease along the Newton step)"
            )
        r, R = r_t, R_t
        ev = ev_t if ev_t.gradient.size else evaluate(
            geom, r, R, rest_length, gravity, force, torque, friction=friction
        )
    raise EquilibriumError(
        f"no equilibrium after {options.max_iterations} iterations: residual force "
        f"{res_f:.3e} N (tolerance {tol_f:g}), moment {res_m:.3e} N·m (tolerance {tol_m:g})"
    )


def _negative_curvature(H: FloatArray) -> FloatArray | None:
    """Unit eigenvector of a clearly negative smallest eigenvalue of ``H``, else None.

    "Clearly" is the threshold of ``EquilibriumResult.stable``; a positive-definite
    ``H`` (the usual case) is recognised by one Cholesky factorisation.
    """
    try:
        np.linalg.cholesky(H)
        return None
    except np.linalg.LinAlgError:
        pass
    lam, vecs = np.linalg.eigh(H)
    if not lam[0] < -1e-9 * max(abs(lam[-1]), 1.0):
        return None
    return vecs[:, 0]


def _escape_saddle(
    geom: Geometry, r: FloatArray, R: FloatArray, ev: Evaluation, rest_length: FloatArray,
    gravity: FloatArray, force: FloatArray, torque: FloatArray,
    friction: FrictionState | None = None,
) -> tuple[FloatArray, FloatArray, Evaluation] | None:
    """Leave a converged saddle point along the direction of negative curvature.

    Newton finds stationary points, and from a cold start it can land on a saddle
    while a stable equilibrium exists.  When the Hessian at a converged point is not
    positive definite (Cholesky fails) and its smallest eigenvalue is clearly
    negative, step along ± its eigenvector, starting at the step cap and halving, and
    keep the first point that lowers the energy (torque work included) beyond its
    rounding floor; Newton then goes on from there.  Returns None at a minimum or
    when the energy is flat along that direction (a degenerate, e.g. all-slack, state
    stays ``stable=False``).  A saddle reached with no iterations or escapes left
    raises ``EquilibriumError`` in the caller (so that a cold start falls back to the
    continuation) rather than being returned as converged.
    """
    vec = _negative_curvature(ev.hessian)
    if vec is None:
        return None
    nb = geom.n_free
    palm_rot = slice(6 * geom.palm + 3, 6 * geom.palm + 6)
    v = _cap(vec * 1e6, nb)  # the longest step the caps allow along v
    noise = _NOISE * (abs(ev.energy) + 1e-3)
    for _ in range(30):
        best = None
        for d in (v, -v):
            r_t, R_t = _apply(r, R, d, nb)
            e_t = evaluate(geom, r_t, R_t, rest_length, gravity, force, torque, gradient=False,
                           friction=friction)
            change = e_t.energy - float(np.dot(torque, d[palm_rot])) - ev.energy
            if change < -noise and (best is None or change < best[0]):
                best = (change, r_t, R_t)
        if best is not None:
            _, r_t, R_t = best
            return r_t, R_t, evaluate(geom, r_t, R_t, rest_length, gravity, force, torque,
                                      friction=friction)
        v = 0.5 * v
    return None


def _activation_step(geom: Geometry, ev: Evaluation, J: FloatArray,
                     step: FloatArray) -> FloatArray:
    """Newton step on the piecewise-quadratic model of the tension-only elements.

    ``V`` holds ``½ k max(0, s)²`` per element, so the Hessian of a slack element is
    zero and a step computed there ignores that the element becomes taut part of the
    way along it (with stiff tendons, steps of metres that the line search cuts to
    nothing).  Here every slack element that
    the linear prediction ``s + bᵀp`` (``b = Bᵀu``) says turns taut along the step
    enters the model as ``½ k (s + bᵀp)²``: the system becomes
    ``(J + Σ k b bᵀ) p = −(g + Σ k s b)``, which is exact for the piecewise model
    once the active set is right.  Likewise a taut element that the step makes
    clearly slack (predicted stretch below ``−s``) leaves the model.  Repeated until
    the predicted active set is consistent (at most a few rounds); when a result is
    not a descent direction the previous step is kept.  A body contact is the same
    kind of term in its penetration ``−g`` (:mod:`wristctl.statics.contact`), so a
    contact that the step closes (or opens) enters (or leaves) the model likewise.
    Without slack elements or open contacts this costs nothing.  A tendon at its
    tension cap (taut, no axial stiffness: a constant force) is left out: its
    slack/taut switch is not the model's ``½ k s²``, and the line search handles the
    rare step that slackens it.
    """
    cs = geom.contacts
    stretch = np.concatenate((ev.stretch, -ev.contact.gap))
    # With finite faces a contact's penalty is weighted by its face weight w (frozen
    # at the current state for this model); a point off its face (w = 0) is no contact.
    fw = face_weights(cs, ev.contact) if cs.size else None
    if fw is None:
        stiff, free = geom.switch_stiffness, geom.switchable  # constants of the geometry
    else:
        stiff = np.concatenate((geom.stiffness, cs.stiffness * fw[0]))
        free = np.concatenate((geom.tension_only, stiff[geom.n_elements:] > 0.0))
    if geom.has_tension_caps:
        capped = (ev.stretch > 0.0) & (ev.active_stiffness == 0.0)
        if capped.any():
            free = free.copy()
            free[:geom.n_elements] &= ~capped
    taut = (stretch > 0.0) & free
    if not (free & ~taut).any() or _none_can_switch(geom, ev, step, stretch, free):
        return step
    g = ev.gradient
    E = geom.n_elements
    p = step
    rate = _stretch_rates(geom, ev, p)
    for _ in range(_MAX_ACTIVATION_ROUNDS):
        change = stretch + rate
        predicted = (change > 0.0) & free
        on = predicted & ~taut  # slack now, taut along the step: add ½k(s + bᵀp)²
        off = taut & ~predicted & (change < -stretch)  # clearly slack
        if not (np.any(on) or np.any(off)):
            break
        sel = np.flatnonzero(on | off)
        k = stiff[sel] * np.where(on[sel], 1.0, -1.0)
        # b = ∂(stretch)/∂q of the elements and contacts that switch (sel is sorted:
        # elements first), only theirs: most of a state's contacts are open.
        parts = []
        if sel[0] < E:
            parts.append(_length_gradients(geom, ev)[sel[sel < E]])
        if sel[-1] >= E:
            parts.append(-ev.contact.rows_of(sel[sel >= E] - E))
        b = parts[0] if len(parts) == 1 else np.concatenate(parts)
        A = J + (b.T * k) @ b
        rhs = -(g + (k * stretch[sel]) @ b)
        try:
            q = np.linalg.solve(A, rhs)
        except np.linalg.LinAlgError:
            break
        if not (np.all(np.isfinite(q)) and float(g @ q) < 0.0):
            break
        rate_q = _stretch_rates(geom, ev, q)
        p = q
        if np.array_equal(predicted, (stretch + rate_q > 0.0) & free):
            break
        rate = rate_q
    return p


#: Relative margin of :func:`_none_can_switch`'s bounds over the rates the full test
#: computes (exact bounds, rounded rates).
_BOUND_MARGIN = 1.0 + 1e-9


def _none_can_switch(geom: Geometry, ev: Evaluation, step: FloatArray,
                     stretch: FloatArray, free: NDArray[np.bool_]) -> bool:
    """Whether no term of the activation step can switch along ``step``.

    Each term's linear rate is bounded by the step's largest body translation ``t``
    and rotation ``r``: an element's ``|u·(δx_b − δx_a)| ≤ 2 (t + r ℓ)`` (``ℓ`` the
    longest lever of an end on a free body; the fixed body's ends do not move), a
    contact's by :meth:`~wristctl.statics.contact.ContactKinematics.largest_gap_change`.
    A slack term switches on only if its rate exceeds ``−s``, a taut one off only if
    its rate is below ``−2s``: when every free term is further from switching than
    its bound, the full test would predict no switch either.
    """
    nb = geom.n_free
    q = step.reshape(nb, 2, 3)
    t_max, r_max = np.sqrt(np.einsum("bki,bki->bk", q, q)).max(axis=0).tolist()
    distance = np.where(free, np.where(stretch > 0.0, 2.0 * stretch, -stretch), np.inf)
    E = geom.n_elements
    if E and float(distance[:E].min()) <= 2.0 * (t_max + r_max * geom.lever_max) * _BOUND_MARGIN:
        return False
    if distance.size > E:
        bound = ev.contact.largest_gap_change(t_max, r_max) * _BOUND_MARGIN
        return float(distance[E:].min()) > bound
    return True


def _stretch_rates(geom: Geometry, ev: Evaluation, step: FloatArray) -> FloatArray:
    """Linear change along ``step`` of every element's stretch [m] and every contact's
    penetration ``−g`` [m], shape (E + C,): ``∂L_e/∂q · step`` (:func:`_length_gradients`
    without forming it) and ``−∂g/∂q · step``, but 0 for a contact the step cannot
    reach (:meth:`~wristctl.statics.contact.ContactKinematics.within_reach`: it is
    open and stays open to first order, which 0 predicts as well)."""
    nb = geom.n_free
    moves = np.zeros((nb + 1, 6))  # row n_free: the fixed body
    moves[:nb] = step.reshape(nb, 6)
    m = moves[geom.end_body]  # (2E, 6): each end's body's move
    # An end x = r + a moves by δr + δφ × a (a: the world arm; the fixed body's ends
    # do not move, their row of ``moves`` is zero).
    dx = m[:, :3] + cross_rows(m[:, 3:], ev._arms)
    E = geom.n_elements
    length = np.einsum("ei,ei->e", ev.directions, dx[E:] - dx[:E])
    if not geom.contacts.size:
        return length
    contact = np.zeros(geom.contacts.size)
    near = ev.contact.within_reach(step)
    if near.size:
        contact[near] = -ev.contact.gap_change(step, near)
    return np.concatenate((length, contact))


def _length_gradients(geom: Geometry, ev: Evaluation) -> FloatArray:
    """``∂L_e/∂q`` of every element, shape (E, 6·n_free): ``uᵀ B_e`` without forming B.

    An end ``x = r + a`` on a free body moves by ``δr + δφ × a``, so the length of
    element ``e = (x_a, x_b)`` changes by ``u·(δx_b − δx_a)`` with the row
    ``±(u, a × u)`` in the end's body columns.
    """
    E, nb = geom.n_elements, geom.n_free
    u = ev.directions
    arms = ev._arms
    rows = np.zeros((E, nb + 1, 6))  # the extra body column collects the fixed body
    idx = np.arange(E)
    for sign, ends in ((-1.0, idx), (1.0, idx + E)):
        body = geom.end_body[ends]
        rows[idx, body, :3] += sign * u
        rows[idx, body, 3:] += sign * cross_rows(arms[ends], u)
    return rows[:, :nb].reshape(E, 6 * nb)


def _residual_jacobian(H: FloatArray, g: FloatArray, torque: FloatArray,
                       geom: Geometry) -> FloatArray:
    """Jacobian of the residual ``g`` in the re-centred coordinates: ``H − ½[m_b]×``.

    The residual's rotation part is the world moment ``m_b − τ_b`` of each body, with
    ``m_b = Σ a × F`` the moment of the conservative forces (elements, weight).
    Differentiating it along ``R ← exp([δ]×) R`` gives the symmetric Hessian of the
    energy plus the skew term ``−½[m_b]×`` (``[u]×[v]× − [v]×[u]× = [u × v]×``).
    Without an external torque ``m_b → 0`` at the solution and the symmetric Hessian
    alone still converges quadratically; with a torque ``m_palm → τ`` and leaving the
    term out makes Newton converge only linearly.  So without a torque ``H`` itself is
    returned:
    the skew term shrinks with the residual and does not change the convergence
    order, and skipping it keeps the common warm solve cheap.
    """
    if not torque.any():
        return H
    J = H.copy()
    nb = geom.n_free
    m = g.reshape(nb, 6)[:, 3:].copy()
    m[geom.palm] += torque
    Jv = J.reshape(nb, 6, nb, 6)
    for b in range(nb):
        x, y, z = 0.5 * m[b]
        Jv[b, 3:, b, 3:] -= np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return J


def _newton_step(J: FloatArray, H: FloatArray, g: FloatArray) -> FloatArray:
    """Newton step ``p = −J⁻¹ g``, regularised when it is not a descent direction.

    ``J`` is the residual's Jacobian (:func:`_residual_jacobian`), ``H`` the
    symmetric Hessian of the energy.  Near a minimum the plain solve with ``J`` is
    the step; when it is not a descent direction (``gᵀp ≥ 0``, ``H`` indefinite far
    from a solution), solve ``(H + μD) p = −g`` with the smallest tried μ that makes
    the matrix positive definite (Cholesky test), ``D`` the Hessian's diagonal.
    """
    try:
        p = np.linalg.solve(J, -g)
        if float(g @ p) < 0.0 and np.all(np.isfinite(p)):
            return p
    except np.linalg.LinAlgError:
        pass  # singular: fall through to the regularised step
    diag = np.abs(np.diag(H))
    D = np.diag(np.where(diag > 0.0, diag, 1.0))
    mu = 1e-8
    for _ in range(30):
        A = H + mu * D
        try:
            np.linalg.cholesky(A)
        except np.linalg.LinAlgError:
            mu *= 10.0
            continue
        return np.linalg.solve(A, -g)
    # Unreachable for a finite Hessian: μ = 1e22 makes any symmetric matrix definite.
    raise EquilibriumError("could not regularise the Hessian (non-finite entries?)")


def _cap(step: FloatArray, nb: int) -> FloatArray:
    sq = np.square(step.reshape(nb, 2, 3)).sum(axis=2).max(axis=0)  # per kind, worst body
    ratio = max(sq[0] / MAX_TRANSLATION_STEP_M**2, sq[1] / MAX_ROTATION_STEP_RAD**2)
    return step / np.sqrt(ratio) if ratio > 1.0 else step


def _apply(
    r: FloatArray, R: FloatArray, step: FloatArray, nb: int
) -> tuple[FloatArray, FloatArray]:
    s = step.reshape(nb, 6)
    return r + s[:, :3], np.array([small_rotation_matrix(*w) for w in s[:, 3:].tolist()]) @ R
