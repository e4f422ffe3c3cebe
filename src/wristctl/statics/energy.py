"""Total potential energy of the tensegrity, its exact gradient and exact Hessian.

Generalised coordinates are re-centred at the current state: for each free body
``b`` a translation increment ``δr_b`` and a world-frame rotation increment ``δφ_b``
with ``R_b ← exp([δφ_b]×) R_b``.  The coordinate vector is ordered
``[δr_0, δφ_0, δr_1, δφ_1, …]`` (6 per free body, in configuration order).

Energy (README Conventions for units and signs)::

    V = Σ_e ½ k_e s_e² − Σ_b m_b g·x_com,b − F·r_palm + Σ_c ½ k_c min(0, g_c)²

with ``s_e = L_e − L0_e`` for elements in tension, and ``s_e = 0`` for tension-only
elements that are slack; a tendon with a tension cap ``T_max`` (``max_tension_N``)
holds ``T_max (s_e − T_max/(2 k_e))`` instead where ``k_e s_e > T_max`` (its drive
pays out: the rest length grows to ``L_e − T_max/k_e``, a constant force ``T_max``,
the same energy and force at the cap, so ``V`` stays C¹); ``g_c`` is the gap of a body contact
(:mod:`wristctl.statics.contact`, a one-sided penalty).  A constant external torque
``τ`` does the work ``τ·δφ`` along a step; the solver accounts for it (it is not a
function of the pose alone).

For a point ``x = r + exp([φ]×) a`` with ``∂V/∂x = F`` the second-order term of the
exponential map contributes ``½(F aᵀ + a Fᵀ) − (F·a) I`` to the body's rotation
block: this is the "rotational" part of the Hessian that a Gauss–Newton or
small-angle model leaves out.  Everything is vectorised over elements.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from wristctl.config.wrist import WristConfig
from wristctl.statics.contact import (
    ContactKinematics,
    ContactSet,
    contact_energy,
    contact_forces,
    contact_gradient,
    contact_hessian,
    contact_kinematics,
    contacts_from_shapes,
    face_weights,
    no_contact_kinematics,
)
from wristctl.statics.friction import FrictionState, FrictionTerms, friction_terms
from wristctl.statics.rotations import skew

FloatArray = NDArray[np.float64]
_EYE3 = np.eye(3)


@dataclass(frozen=True, eq=False)
class Geometry:
    """The mechanism as arrays, built once from a :class:`WristConfig`.

    Attributes
    ----------
    free_bodies : tuple of str
        Names of the free bodies, in coordinate order.
    palm : int
        Index of the palm among the free bodies (the wrench acts on it).
    element_names, element_kinds : tuple of str
    end_body : ndarray of int, shape (2E,)
        For each element end (all ends ``a`` first, then all ends ``b``) the free
        body index, or ``n_free`` for the fixed body.
    end_local : ndarray, shape (2E, 3)
        End coordinates in the body frame (world coordinates for the fixed body) [m].
    stiffness : ndarray, shape (E,) [N/m]
    rest_length : ndarray, shape (E,)
        Configured rest / free lengths [m]; tendon entries are the neutral values.
    tension_only : ndarray of bool, shape (E,)
    max_tension : ndarray, shape (E,)
        Tension cap of every element [N]: ``inf`` where there is none (every
        element without ``max_tension_N``).
    tendons : ndarray of int, shape (n_tendons,)
        Element indices of the tendons, in configuration order.
    mass : ndarray, shape (n_free,) [kg]
    com_local : ndarray, shape (n_free, 3) [m]
    contacts : ContactSet
        Point-on-plane body contacts (empty without a ``contact`` configuration).
    """

    free_bodies: tuple[str, ...]
    palm: int
    fixed_body: str
    element_names: tuple[str, ...]
    element_kinds: tuple[str, ...]
    end_body: NDArray[np.intp]
    end_local: FloatArray
    stiffness: FloatArray
    rest_length: FloatArray
    tension_only: FloatArray
    max_tension: FloatArray
    tendons: NDArray[np.intp]
    mass: FloatArray
    com_local: FloatArray
    # Precomputed incidence data (derived from the above).
    end_onehot: FloatArray  # (n_free, 2E): 1 where an end sits on a free body
    ends_a_free: NDArray[np.intp]  # element indices whose end a is on a free body
    ends_b_free: NDArray[np.intp]
    translation_B: FloatArray  # (E, 3, n_free, 6): ∂d_e/∂(δr) parts, constant
    end_index: NDArray[np.intp]  # arange(2E), for gathering per-end rows
    compressive: NDArray[np.bool_]  # ~tension_only
    contacts: ContactSet
    no_contact: ContactKinematics  # the (shared, empty) contact state without contacts

    @property
    def n_free(self) -> int:
        """Number of free bodies."""
        return len(self.free_bodies)

    @property
    def n_elements(self) -> int:
        """Number of elements."""
        return len(self.element_names)

    @cached_property
    def has_tension_caps(self) -> bool:
        """Whether any element has a finite ``max_tension`` (else the cap is never
        looked at)."""
        return bool(np.isfinite(self.max_tension).any())

    @cached_property
    def lever_max(self) -> float:
        """The longest lever of an element end on a free body about its origin [m]
        (0 when no end is on one)."""
        free = self.end_local[self.end_body < self.n_free]
        return float(np.sqrt((free * free).sum(axis=1)).max()) if free.size else 0.0

    @cached_property
    def switch_stiffness(self) -> FloatArray:
        """The stiffness of every one-sided term, the elements' then the contacts'
        [N/m], shape (E + C,) (the solver's activation step)."""
        return np.concatenate((self.stiffness, np.full(self.contacts.size,
                                                       self.contacts.stiffness)))

    @cached_property
    def switchable(self) -> NDArray[np.bool_]:
        """Which terms of :attr:`switch_stiffness` turn on and off (tension-only
        elements; contacts of positive stiffness), before a state's tension caps and
        face weights take some out, shape (E + C,)."""
        return np.concatenate((self.tension_only, np.full(self.contacts.size,
                                                          self.contacts.stiffness > 0.0)))

    @classmethod
    def from_config(cls, config: WristConfig, palm: str = "palm") -> Geometry:
        """Build the arrays from a validated configuration."""
        free = [b.name for b in config.free_bodies]
        if palm not in free:
            raise ValueError(f"the palm body {palm!r} must be a free body; free bodies: {free}")
        fixed = next(b.name for b in config.bodies if b.fixed)
        node_by_name = {n.name: n for n in config.nodes}
        body_index = {name: i for i, name in enumerate(free)}
        nb = len(free)
        E = len(config.elements)
        end_body = np.empty(2 * E, dtype=np.intp)
        end_local = np.empty((2 * E, 3))
        for side in (0, 1):
            for e, el in enumerate(config.elements):
                node = node_by_name[el.nodes[side]]
                end_body[side * E + e] = body_index.get(node.body, nb)
                end_local[side * E + e] = node.position_m
        onehot = np.zeros((nb, 2 * E))
        free_ends = np.flatnonzero(end_body < nb)
        onehot[end_body[free_ends], free_ends] = 1.0
        ends_a_free = np.flatnonzero(end_body[:E] < nb)
        ends_b_free = np.flatnonzero(end_body[E:] < nb)
        tB = np.zeros((E, 3, nb, 6))
        tB[ends_b_free, :, end_body[E + ends_b_free], :3] += _EYE3
        tB[ends_a_free, :, end_body[ends_a_free], :3] -= _EYE3
        return cls(
            free_bodies=tuple(free),
            palm=body_index[palm],
            fixed_body=fixed,
            element_names=tuple(e.name for e in config.elements),
            element_kinds=tuple(e.kind for e in config.elements),
            end_body=end_body,
            end_local=end_local,
            stiffness=np.array([e.stiffness_N_per_m for e in config.elements]),
            rest_length=np.array([e.rest_length_m for e in config.elements]),
            tension_only=np.array([e.tension_only for e in config.elements]),
            max_tension=np.array([math.inf if e.max_tension_N is None else e.max_tension_N
                                  for e in config.elements]),
            tendons=np.array(
                [i for i, e in enumerate(config.elements) if e.kind == "tendon"], dtype=np.intp
            ),
            mass=np.array([b.mass_kg for b in config.free_bodies]),
            com_local=np.array([b.com_m for b in config.free_bodies]),
            end_onehot=onehot,
            ends_a_free=ends_a_free,
            ends_b_free=ends_b_free,
            translation_B=tB,
            end_index=np.arange(2 * E),
            compressive=~np.array([e.tension_only for e in config.elements]),
            contacts=(ContactSet.empty() if config.contact is None
                      else contacts_from_shapes(config.contact, body_index, nb)),
            no_contact=no_contact_kinematics(nb),
        )


class Evaluation:
    """Energy and derivatives at one state.

    The Hessian and the element Jacobian are computed on first access from the
    quantities kept here, so a solve that converges on a gradient check never pays
    for a Hessian it does not use.

    Attributes
    ----------
    energy : float
        Pose-dependent potential [J] (elastic + gravity − F·r_palm).
    gradient : ndarray, shape (6·n_free,)
        ∂V/∂q: per body the force [N] then the moment about the body origin [N·m],
        with sign such that equilibrium is ``gradient = 0`` (minus the resultant).
        Empty for an energy-only evaluation.
    ends_world : ndarray, shape (2E, 3)
        Element end positions in the world [m] (all ends a, then all ends b).
    lengths, stretch, tensions : ndarray, shape (E,)
        [m], [m] (L − L0), [N].
    directions : ndarray, shape (E, 3)
        Unit vectors from end a to end b.
    active_stiffness : ndarray, shape (E,)
        ``k`` where the element carries load, else 0 [N/m].
    contact : ContactKinematics
        Gaps [m] and their derivatives of the body contacts.
    contact_forces : ndarray, shape (C,)
        Contact force magnitudes [N] (≥ 0; > 0 exactly where a contact is active).
    friction : FrictionTerms or None
        The contacts' friction at this state (:mod:`wristctl.statics.friction`), None
        for a solve without it; its energy and gradient are in the totals above.
    """

    __slots__ = (
        "_B", "_H", "_M", "_arms", "_geom", "active_stiffness", "contact", "contact_forces",
        "directions", "ends_world", "energy", "friction", "gradient", "lengths", "stretch",
        "tensions",
    )

    def __init__(self, geom: Geometry, energy: float, gradient: FloatArray,
                 ends: FloatArray, arms: FloatArray, lengths: FloatArray,
                 stretch: FloatArray, tensions: FloatArray, directions: FloatArray,
                 active_stiffness: FloatArray, M: FloatArray | None,
                 contact: ContactKinematics, contact_forces: FloatArray) -> None:
        self._geom = geom
        self.energy = energy
        self.gradient = gradient
        self.ends_world = ends
        self._arms = arms
        self.lengths = lengths
        self.stretch = stretch
        self.tensions = tensions
        self.directions = directions
        self.active_stiffness = active_stiffness
        self._M = M
        self.contact = contact
        self.contact_forces = contact_forces
        self.friction: FrictionTerms | None = None
        self._B: FloatArray | None = None
        self._H: FloatArray | None = None

    @property
    def B(self) -> FloatArray:
        """∂d_e/∂q, the element-vector Jacobian, shape (E, 3, 6·n_free)."""
        if self._B is None:
            geom = self._geom
            E, nb = geom.n_elements, geom.n_free
            S = skew(self._arms)
            B = geom.translation_B.copy()
            ia, ib = geom.ends_a_free, geom.ends_b_free
            B[ia, :, geom.end_body[ia], 3:] = S[ia]
            B[ib, :, geom.end_body[E + ib], 3:] = -S[E + ib]
            self._B = B.reshape(E, 3, 6 * nb)
        return self._B

    @property
    def hessian(self) -> FloatArray:
        """Exact Hessian ∂²V/∂q², shape (6·n_free, 6·n_free), symmetric."""
        if self._H is None:
            if self._M is None:
                raise ValueError("an energy-only evaluation has no Hessian")
            geom = self._geom
            E, nb = geom.n_elements, geom.n_free
            L = np.maximum(self.lengths, 1e-15)
            u = self.directions
            t_over_L = self.tensions / L
            # Element Hessian wrt d: k uuᵀ + (T/L)(I − uuᵀ) for elements in tension.
            K = (u[:, :, None] * u[:, None, :]) * (self.active_stiffness - t_over_L)[:, None, None]
            K += t_over_L[:, None, None] * _EYE3
            Bf = self.B
            KB = K @ Bf
            H = Bf.reshape(3 * E, 6 * nb).T @ KB.reshape(3 * E, 6 * nb)
            # Second-order term of the exponential map, per body: ½(M + Mᵀ) − tr(M) I,
            # M = Σ F aᵀ over the body's ends and its weight.
            M = self._M
            rot = M + M.transpose(0, 2, 1)
            rot *= 0.5
            rot -= (M[:, 0, 0] + M[:, 1, 1] + M[:, 2, 2])[:, None, None] * _EYE3
            idx = np.arange(nb)
            Hv = H.reshape(nb, 6, nb, 6)
            Hv[idx, 3:, idx, 3:] += rot
            if geom.contacts.size:
                cs = geom.contacts
                H += contact_hessian(cs, self.contact, self.contact_forces, nb,
                                     face_weights(cs, self.contact))
            if self.friction is not None:
                H += self.friction.hessian(nb)
            self._H = H
        return self._H


def node_positions(
    geom: Geometry, positions: FloatArray, rotations: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """World positions and world-frame arms of every element end.

    Parameters
    ----------
    geom : Geometry
    positions : ndarray, shape (n_free, 3)
        Body origins in the world [m].
    rotations : ndarray, shape (n_free, 3, 3)
        Body rotation matrices (body → world).

    Returns
    -------
    ends : ndarray, shape (2E, 3)
        World positions [m].
    arms : ndarray, shape (2E, 3)
        ``R_b s`` for ends on free bodies (the lever about the body origin) [m];
        the world position for ends on the fixed body.
    """
    nb = geom.n_free
    Rt = np.empty((nb + 1, 3, 3))
    Rt[:nb] = rotations.transpose(0, 2, 1)
    Rt[nb] = _EYE3
    arms = (geom.end_local @ Rt)[geom.end_body, geom.end_index]
    r_full = np.zeros((nb + 1, 3))
    r_full[:nb] = positions
    return r_full[geom.end_body] + arms, arms


def evaluate(
    geom: Geometry,
    positions: FloatArray,
    rotations: FloatArray,
    rest_length: FloatArray,
    gravity: FloatArray,
    force: FloatArray,
    torque: FloatArray,
    *,
    gradient: bool = True,
    friction: FrictionState | None = None,
) -> Evaluation:
    """Energy and (when ``gradient``) its gradient; the Hessian follows on demand.

    Parameters
    ----------
    geom : Geometry
    positions : ndarray, shape (n_free, 3)
        Body origins [m].
    rotations : ndarray, shape (n_free, 3, 3)
        Body → world rotation matrices.
    rest_length : ndarray, shape (E,)
        Rest length of every element [m].
    gravity : ndarray, shape (3,)
        Gravitational acceleration in the world frame [m/s²].
    force, torque : ndarray, shape (3,)
        External force at the palm frame origin [N] and torque [N·m], world frame.
    gradient : bool
        False for an energy-only evaluation (line search).
    friction : FrictionState, optional
        The solve's frozen friction inputs
        (:func:`~wristctl.statics.friction.friction_state`); None: no friction terms
        (not even their arithmetic).

    Returns
    -------
    Evaluation
    """
    E = geom.n_elements
    nb = geom.n_free
    ends, arms = node_positions(geom, positions, rotations)
    d = ends[E:] - ends[:E]
    L = np.sqrt(np.einsum("ei,ei->e", d, d))
    stretch = L - rest_length
    k_act = np.where((stretch > 0.0) | geom.compressive, geom.stiffness, 0.0)
    T = k_act * stretch
    elastic = 0.5 * float(T @ stretch)
    capped = geom.max_tension < T if geom.has_tension_caps else None
    if capped is not None and capped.any():
        # Capped tendons: constant force T_max, energy T_max (s − T_max/(2k)) (the
        # quadratic's value and slope at the cap), no axial stiffness.
        tm, kc_ = geom.max_tension[capped], geom.stiffness[capped]
        elastic += float(np.sum(tm * (stretch[capped] - 0.5 * tm / kc_)
                                - 0.5 * T[capped] * stretch[capped]))
        T = np.where(capped, geom.max_tension, T)
        k_act = np.where(capped, 0.0, k_act)
    com_arm = np.einsum("bij,bj->bi", rotations, geom.com_local)
    weight = geom.mass[:, None] * gravity  # m g per body, the gravity force [N]
    energy = elastic - float(np.einsum("bi,bi->", weight, positions + com_arm))
    energy -= float(force @ positions[geom.palm])
    u = d / np.maximum(L, 1e-15)[:, None]
    if geom.contacts.size:
        ck = contact_kinematics(geom.contacts, positions, rotations)
        fw = face_weights(geom.contacts, ck)  # None: infinite planes
        wc = None if fw is None else fw[0]
        fc = contact_forces(geom.contacts, ck.gap, wc)
        energy += contact_energy(geom.contacts, ck.gap, wc)
    else:
        ck = geom.no_contact
        fc = ck.gap
        fw = None
    ft = None
    if friction is not None:
        ft = friction_terms(friction, geom.contacts, rotations, ck, gradient)
        energy += ft.energy
    if not gradient:
        ev = Evaluation(geom, energy, np.empty(0), ends, arms, L, stretch, T, u, k_act, None,
                        ck, fc)
        ev.friction = ft
        return ev
    f = T[:, None] * u  # ∂V/∂d_e
    F = np.concatenate((-f, f))  # ∂V/∂x at each end
    # Per body M = Σ F aᵀ (weight included): its skew part is the moment Σ a × F and
    # its symmetric part enters the Hessian.
    M = (geom.end_onehot @ (F[:, :, None] * arms[:, None, :]).reshape(2 * E, 9)).reshape(nb, 3, 3)
    M -= weight[:, :, None] * com_arm[:, None, :]
    grad = np.empty((nb, 6))
    grad[:, :3] = geom.end_onehot @ F - weight
    grad[:, 3] = M[:, 2, 1] - M[:, 1, 2]
    grad[:, 4] = M[:, 0, 2] - M[:, 2, 0]
    grad[:, 5] = M[:, 1, 0] - M[:, 0, 1]
    grad[geom.palm, :3] -= force
    grad[geom.palm, 3:] -= torque
    g = grad.reshape(-1)
    if fc.size:
        g += contact_gradient(ck, fc, geom.contacts, fw)
    ev = Evaluation(geom, energy, g, ends, arms, L, stretch, T, u, k_act, M, ck, fc)
    if ft is not None:
        g += ft.gradient
        ev.friction = ft
    return ev


def rest_length_sensitivity(geom: Geometry, ev: Evaluation) -> FloatArray:
    """∂(gradient)/∂(tendon rest lengths) at an evaluation.

    ``∂V/∂L0_e = −T_e``, so ``∂g/∂L0_e = −B_eᵀ k_e u_e`` for an element in tension.

    Returns
    -------
    ndarray, shape (6·n_free, n_tendons)
        [N/m] and [N·m/m] per unit rest-length change.
    """
    t = geom.tendons
    ku = ev.active_stiffness[t, None] * ev.directions[t]  # (n_t, 3)
    return -np.einsum("eij,ei->je", ev.B[t], ku)
