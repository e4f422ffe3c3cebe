"""Lagged, regularised Coulomb friction at the body contacts (off unless μ > 0).

The incremental-potential form of quasi-static friction (as IPC's lagged friction):
each solve takes, per contact that is loaded at its *start state*, a stick anchor
``z₀`` in the plane body's frame (where the contact point lies at the start, or, when
the start's own solve anchored the contact, where the start's friction force carries
over: :func:`friction_state`), a tangent basis ``T`` (3 × 2, in the plane body's
frame, at the start: the plane's two in-plane directions, or the cylinder's axis and
circumference at the point) and the start's normal force ``λ`` (the contact's penalty
force, face weight included).  All three are frozen during the solve, so the solve
stays an energy minimisation.  The slip is the
contact point's displacement from its anchor in the plane body's frame, on that basis::

    u = Tᵀ (R_Bᵀ y − z₀),   y = x − r_B   (2 components) [m]

and the friction potential per contact is ``D = μ λ f₀(|u|)`` with the C¹ Huber
regulariser ``f₀(s) = s²/(2ε)`` for ``s < ε`` and ``s − ε/2`` above (``ε`` =
``friction_slip_m``): below ε a tangential spring of stiffness ``μλ/ε``, above it the
constant sliding force ``μλ``.

Derivatives.  With ``τ_k = R_B t_k`` the world tangent, ``u_k + t_k·z₀ = τ_k·y`` has
the derivatives of a plane gap ``n·y`` with ``n → τ_k`` (:mod:`wristctl.statics.contact`
lists them; the tangent turns with body B as the normal does).  So, with
``c = μλ ∇f₀(u)`` and ``J`` the two rows ``∂u_k/∂q``::

    ∇D = Σ_k c_k ∇(τ_k·y),   ∇²D = μλ Jᵀ ∇²f₀ J + Σ_k c_k ∇²(τ_k·y)

``∇²f₀ = I/ε`` below ε and ``(I − ûûᵀ)/|u|`` above (both positive semi-definite).
The lagged normal force and basis are the model's approximation: a contact that opens
during a solve still carries its start's friction until the next solve, and a contact
that closes during it carries none (the next solve, warm-started from it, does).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wristctl.statics.contact import (
    ContactKinematics,
    ContactSet,
    add_plane_curvature,
    plane_rows,
    with_fixed_body,
)

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class FrictionState:
    """The frozen inputs of one solve's friction (K loaded contacts at the start).

    Attributes
    ----------
    index : ndarray of int, shape (K,)
        Contacts (into the :class:`~wristctl.statics.contact.ContactSet`) loaded at the
        start state.
    anchor : ndarray, shape (K, 3)
        ``z₀``: each contact point in its plane body's frame at the start [m].
    tangent : ndarray, shape (K, 3, 2)
        ``T``: the tangent basis in the plane body's frame (orthonormal columns).
    weight : ndarray, shape (K,)
        ``μ λ``: the sliding force of each contact [N].
    slip_m : float
        ``ε``: the slip at which friction is fully developed [m].
    """

    index: NDArray[np.intp]
    anchor: FloatArray
    tangent: FloatArray
    weight: FloatArray
    slip_m: float

    @property
    def size(self) -> int:
        """Number of contacts with friction K."""
        return int(self.index.size)


def _plane_tangents(normal: FloatArray) -> FloatArray:
    """An orthonormal basis (3, 2) of the plane ⊥ each unit ``normal`` (C, 3)."""
    # Cross with the coordinate axis least aligned with n: never degenerate.
    axis = np.zeros_like(normal)
    axis[np.arange(normal.shape[0]), np.argmin(np.abs(normal), axis=1)] = 1.0
    t1 = np.cross(normal, axis)
    t1 /= np.linalg.norm(t1, axis=1)[:, None]
    t2 = np.cross(normal, t1)
    return np.stack((t1, t2), axis=2)


def friction_state(cs: ContactSet, rotations: FloatArray, contact: ContactKinematics,
                   forces: FloatArray, history: FrictionTerms | None = None
                   ) -> FrictionState | None:
    """The friction inputs of a solve started from a converged state.

    Each contact loaded at the start gets a fresh anchor where its point lies (no
    tangential force at the start), unless ``history`` (the start's own friction,
    :attr:`Evaluation.friction`) anchored it: then its anchor is placed so that the
    start's friction force carries over, clipped to the new Coulomb limit: the slip
    ``f ε/(μλ)`` of the new spring ``μλ/ε`` carrying the old force ``f``, at most ``ε``
    long (a sliding contact's anchor is dragged along behind its point).  So an
    equilibrium solved again from itself with the same inputs is the same equilibrium.

    Parameters
    ----------
    cs : ContactSet
        With ``friction_coefficient`` > 0.
    rotations : ndarray, shape (n_free, 3, 3)
        Body → world rotations of the start state.
    contact : ContactKinematics
        The start state's contact kinematics (its evaluation's).
    forces : ndarray, shape (C,)
        The start state's contact forces [N] (face weight included).
    history : FrictionTerms, optional
        The start state's friction (None: a start without friction history, such as a
        cold solve's or a frictionless model's result).

    Returns
    -------
    FrictionState or None
        None when no contact is loaded at the start (friction contributes nothing).

    Raises
    ------
    ValueError
        The start's contact arrays do not match the contact set (a start of another
        mechanism).
    """
    if forces.shape != (cs.size,):
        raise ValueError(f"the start state has {forces.shape[0]} contact forces, this "
                         f"mechanism {cs.size} contacts: warm-start from its own results")
    idx = np.flatnonzero(forces > 0.0)
    if not idx.size or cs.friction_coefficient <= 0.0:
        return None
    RB = with_fixed_body(rotations)[cs.plane_body[idx]]
    z = np.einsum("cji,cj->ci", RB, contact.offset_from_plane_body[idx])
    n0 = cs.normal_local[idx]
    tangent = _plane_tangents(n0)
    if cs.cylinder is not None:
        cyl = np.flatnonzero(cs.cylinder[idx])
        if cyl.size:
            # On a cylinder: its axis and the circumference through the point.
            n, zc = n0[cyl], z[cyl]
            radial = zc - np.einsum("ci,ci->c", n, zc)[:, None] * n
            radial /= np.linalg.norm(radial, axis=1)[:, None]
            tangent[cyl] = np.stack((n, np.cross(n, radial)), axis=2)
    anchor = z.copy()
    if history is not None and history.state.size:
        old = history.state
        both, new_at, old_at = np.intersect1d(idx, old.index, return_indices=True)
        if both.size:
            # The start's friction force on each slip, as the slip of the new spring
            # μλ/ε that carries it, no longer than ε (the new Coulomb limit μλ).
            u = history.forces[old_at] * (cs.friction_slip_m
                                          / (cs.friction_coefficient * forces[both]))[:, None]
            s = np.sqrt(np.einsum("ck,ck->c", u, u))
            kept = u * np.minimum(1.0, cs.friction_slip_m / np.maximum(s, 1e-300))[:, None]
            carried = np.einsum("cik,ck->ci", old.tangent[old_at], kept)  # B's frame
            t_new = tangent[new_at]
            anchor[new_at] = z[new_at] - np.einsum(
                "cik,cjk,cj->ci", t_new, t_new, carried)
    return FrictionState(idx, anchor, tangent, cs.friction_coefficient * forces[idx],
                         cs.friction_slip_m)


@dataclass(frozen=True, eq=False)
class FrictionTerms:
    """Friction's energy, gradient and (on demand) Hessian at one state."""

    state: FrictionState
    """The solve's frozen inputs these terms were evaluated with."""
    energy: float
    gradient: FloatArray
    slip: FloatArray
    """``u`` per contact of ``state``, shape (K, 2) [m]."""
    _hess: tuple[Any, ...] | None

    @property
    def forces(self) -> FloatArray:
        """The friction force on each contact's slip, ``μλ ∇f₀(u)``, shape (K, 2) [N]
        (its norm is at most ``μλ``, reached while sliding); the point feels minus it."""
        u, eps = self.slip, self.state.slip_m
        s = np.sqrt(np.einsum("ck,ck->c", u, u))
        scale = np.where(s < eps, 1.0 / eps, 1.0 / np.maximum(s, eps))
        return (self.state.weight * scale)[:, None] * u

    def hessian(self, n_free: int) -> FloatArray:
        """``∇²D``, shape (6·n_free, 6·n_free) (:mod:`wristctl.statics.friction`)."""
        if self._hess is None:
            raise ValueError("an energy-only evaluation has no friction Hessian")
        fs, cs, ck, tau, rows, coef = self._hess
        nb = n_free
        u = self.slip
        s = np.sqrt(np.einsum("ck,ck->c", u, u))
        eps = fs.slip_m
        # ∇²f₀ on the 2-D slip: I/ε sticking, (I − ûûᵀ)/s sliding.
        hu = np.empty((fs.size, 2, 2))
        stick = s < eps
        hu[stick] = np.eye(2) / eps
        slide = ~stick
        if np.any(slide):
            uh = u[slide] / s[slide, None]
            hu[slide] = (np.eye(2) - uh[:, :, None] * uh[:, None, :]) / s[slide, None, None]
        hu *= fs.weight[:, None, None]
        H = np.einsum("cki,ckl,clj->ij", rows, hu, rows)
        H4 = np.zeros((nb + 1, 6, nb + 1, 6))
        H4[:nb, :, :nb, :] = H.reshape(nb, 6, nb, 6)
        A, B = cs.point_body[fs.index], cs.plane_body[fs.index]
        a, y = ck.lever[fs.index], ck.offset_from_plane_body[fs.index]
        for k in range(2):
            add_plane_curvature(H4, A, B, tau[:, :, k], a, y, coef[:, k])
        return H4[:nb, :, :nb, :].reshape(6 * nb, 6 * nb)


def friction_terms(fs: FrictionState, cs: ContactSet, rotations: FloatArray,
                   ck: ContactKinematics, derivatives: bool = True) -> FrictionTerms:
    """``D = Σ μλ f₀(|u|)`` [J], its gradient (when ``derivatives``) and its Hessian.

    Parameters
    ----------
    fs : FrictionState
        The solve's frozen anchors, bases and sliding forces.
    cs : ContactSet
    rotations : ndarray, shape (n_free, 3, 3)
        Body → world rotations of the current state.
    ck : ContactKinematics
        The current state's contact kinematics (levers and ``y``).
    derivatives : bool
        False for an energy-only evaluation (line search).
    """
    nb = rotations.shape[0]
    idx = fs.index
    y = ck.offset_from_plane_body[idx]
    RB = with_fixed_body(rotations)[cs.plane_body[idx]]
    tau = RB @ fs.tangent  # (K, 3, 2): world tangents
    u = np.einsum("cik,ci->ck", tau, y) - np.einsum("cik,ci->ck", fs.tangent, fs.anchor)
    s = np.sqrt(np.einsum("ck,ck->c", u, u))
    eps = fs.slip_m
    stick = s < eps
    f0 = np.where(stick, 0.5 * s * s / eps, s - 0.5 * eps)
    energy = float(fs.weight @ f0)
    if not derivatives:
        return FrictionTerms(fs, energy, np.empty(0), u, None)
    grad_f0 = np.where(stick[:, None], u / eps, u / np.where(stick, 1.0, s)[:, None])
    coef = fs.weight[:, None] * grad_f0  # (K, 2): the friction force on the slip [N]
    A, B = cs.point_body[idx], cs.plane_body[idx]
    a = ck.lever[idx]
    rows = np.stack([plane_rows(A, B, tau[:, :, k], a, y, nb) for k in range(2)], axis=1)
    gradient = np.einsum("ck,ckj->j", coef, rows)
    return FrictionTerms(fs, energy, gradient, u, (fs, cs, ck, tau, rows, coef))
