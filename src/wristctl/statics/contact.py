"""Unilateral contact between the rigid bodies: point-on-plane penalty terms.

Each contact is a point fixed in one body (body ``A``) and a plane fixed in another
(body ``B``, a point ``p₀`` and an outward unit normal ``n₀`` in B's frame).  The
signed gap is ``g = n·(x − r_B) − n₀·p₀`` with ``x = r_A + R_A a`` and ``n = R_B n₀``;
``g ≥ 0`` is outside.  The energy is the one-sided penalty ``½ k_c min(0, g)²``: a
contact pushes the point out along ``n`` with the force ``f = k_c·max(0, −g)`` and
reaches a penetration of ``f / k_c`` (the stated model error: with the default
``k_c`` = 1e6 N/m a 10 N contact sinks 10 µm, 0.02° of tilt on a 25 mm lever).  The
term is piecewise quadratic in ``g``, like a tension-only element in its stretch, so
the solver's active-set step handles its activation exactly.  A round outline is
sampled at ``rim_points`` points; between two samples the true rim may sink below a
plane by at most ``r (1 − cos(π/n)) sin(tilt)`` (0.1 mm at 30° for n = 24, r = 25 mm).

Derivatives are exact in the re-centred coordinates of :mod:`wristctl.statics.energy`
(``r ← r + δr``, ``R ← exp([δφ]×) R``)::

    ∂g/∂r_A = n,   ∂g/∂φ_A = a × n,   ∂g/∂r_B = −n,   ∂g/∂φ_B = n × y,   y = x − r_B
    ∂²g/∂φ_A² = ½(n aᵀ + a nᵀ) − (n·a) I      ∂²g/∂φ_B² = ½(y nᵀ + n yᵀ) − (n·y) I
    ∂²g/∂φ_B∂r_A = [n]×   ∂²g/∂φ_B∂r_B = −[n]×   ∂²g/∂φ_B∂φ_A = (n·a) I − a nᵀ

with ``a = R_A a_local`` (world lever).  A body index equal to ``n_free`` is the fixed
body, whose coordinates are the world's.  All functions are pure and vectorised over
contacts (flat arrays, no objects) so that a compiled kernel can replace them.

A contact may instead be a point against a cylinder fixed in body B (a plate's
through-opening, or the carpal's round side): the axis is ``n = R_B n₀`` through B's
origin, ``s = |y|² − (n·y)²`` the point's squared distance from it, ``ρ = √s`` and
``g = σ (ρ − R)`` (``R`` in ``offset``; ``σ`` = +1: the point stays outside, −1:
inside).  With ``p = n·y`` (the plane gap above, whose derivatives are listed)::

    ∂s/∂q = 2 y·∂y/∂q − 2 p ∂p/∂q,   ∂g/∂q = σ ∂s/∂q / (2ρ)
    ∇²s = 2 J_yᵀJ_y + 2 Y_A − 2 ∇p∇pᵀ − 2 p ∇²p,   ∇²g = σ ∇²s/(2ρ) − σ ∇g∇gᵀ/ρ

(``J_y = [I, −[a]×]`` at A, ``[−I, 0]`` at B; ``Y_A = ½(y aᵀ + a yᵀ) − (y·a) I`` on
A's rotation.)  The penalty, its force and the solver's treatment are those of a plane.

The contact set of the default mechanism comes from the body shapes of the paper's
Table 2 (:func:`contacts_from_shapes`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from wristctl.config.contact import ContactSpec
from wristctl.statics.rotations import cross_rows, skew

FloatArray = NDArray[np.float64]
_EYE3 = np.eye(3)


@dataclass(frozen=True, eq=False)
class ContactSet:
    """Point-on-plane contacts as flat arrays (C contacts).

    Attributes
    ----------
    pair_names : tuple of str
        Name of each contact pair (``"palm-forearm"``, …).
    pair : ndarray of int, shape (C,)
        Index into ``pair_names`` per contact.
    point_body, plane_body : ndarray of int, shape (C,)
        Free-body index of the point's and the plane's body; ``n_free`` for the fixed one.
    point_local : ndarray, shape (C, 3)
        The point in its body's frame [m].
    normal_local : ndarray, shape (C, 3)
        Outward unit normal of the plane in its body's frame.
    offset : ndarray, shape (C,)
        ``n₀·p₀`` of the plane [m].
    stiffness : float
        Penalty stiffness ``k_c`` [N/m].
    face_radius : ndarray, shape (C,), optional
        Radius of the round face the point presses on, about the plane body's z axis
        [m]; None: infinite planes (today's contacts, no face weight).
    face_band_m : float
        Width of the band inside the face's rim over which a point's force fades to 0
        [m] (with ``face_radius``).
    cylinder : ndarray, shape (C,), optional
        ``σ`` of a point-on-cylinder contact (+1 outside, −1 inside; ``offset`` holds
        its radius) and 0 for a point-on-plane one; None: planes only.
    friction_coefficient : float
        Coulomb's ``μ`` of every contact (0: no friction, :mod:`wristctl.statics.friction`).
    friction_slip_m : float
        The slip at which friction is fully developed ``ε`` [m].
    """

    pair_names: tuple[str, ...]
    pair: NDArray[np.intp]
    point_body: NDArray[np.intp]
    plane_body: NDArray[np.intp]
    point_local: FloatArray
    normal_local: FloatArray
    offset: FloatArray
    stiffness: float
    face_radius: FloatArray | None = None
    face_band_m: float = 0.0
    cylinder: FloatArray | None = None
    friction_coefficient: float = 0.0
    friction_slip_m: float = 1e-4

    @property
    def size(self) -> int:
        """Number of contacts C."""
        return int(self.pair.size)

    @cached_property
    def index(self) -> NDArray[np.intp]:
        """``0 … C−1``, the contacts' own index (for picking one body's value each)."""
        return np.arange(self.size)

    @cached_property
    def signed_offset(self) -> FloatArray:
        """The offset each gap is measured from [m]: ``n₀·p₀`` of a plane, ``σ R`` of a
        cylinder (``g = σ ρ − σ R``), shape (C,)."""
        return self.offset if self.cylinder is None else np.where(
            self.cylinder == 0.0, self.offset, self.cylinder * self.offset)

    @cached_property
    def point_radius(self) -> FloatArray:
        """``|a|``, each point's distance from its body's origin [m] (the world lever's
        length, which no rotation changes), shape (C,)."""
        return np.sqrt(np.einsum("ci,ci->c", self.point_local, self.point_local))

    @cached_property
    def point_radius_max(self) -> float:
        """The largest :attr:`point_radius` [m] (0 without contacts)."""
        return float(self.point_radius.max()) if self.size else 0.0

    @classmethod
    def empty(cls) -> ContactSet:
        """No contacts (a configuration without a ``contact`` section)."""
        z = np.zeros(0, dtype=np.intp)
        return cls((), z, z, z, np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), 0.0)


class ContactKinematics:
    """Gaps and their first derivatives at one state.

    A contact's gap depends on the coordinates of two bodies only, so its derivative
    ``∂g/∂q`` is two blocks of six numbers (:meth:`blocks_of`).  Most contacts of a
    state are open: a solve needs the dense rows of the closed ones (:meth:`rows_of`)
    and the rates along a step of the contacts that step can reach
    (:meth:`within_reach`, :meth:`gap_change`), so derivatives are computed for the
    contacts asked about only, and the dense rows of all (:attr:`rows`) when asked.

    Parameters
    ----------
    gap : ndarray, shape (C,)
        Signed gap [m] (negative: penetration).
    normal, lever, offset_from_plane_body : ndarray, shape (C, 3)
        World normal ``n``, world lever ``a`` of the point about its body origin (the
        world position for the fixed body), and ``y = x − r_B``.
    rows : ndarray, shape (C, 6·n_free), optional
        ``∂g/∂q`` when already known (a compiled kernel's); else ``contacts`` and
        ``n_free`` are given and the derivatives follow from them.
    contacts : ContactSet, optional
    n_free : int, optional
    """

    __slots__ = ("_blocks", "_cs", "_n_free", "_rows", "_y_norm", "gap", "lever", "normal",
                 "offset_from_plane_body")

    def __init__(self, gap: FloatArray, normal: FloatArray, lever: FloatArray,
                 offset_from_plane_body: FloatArray, rows: FloatArray | None = None,
                 contacts: ContactSet | None = None, n_free: int | None = None) -> None:
        if rows is None and (contacts is None or n_free is None):
            raise ValueError("ContactKinematics needs its rows, or the contacts and n_free "
                             "they follow from")
        self.gap = gap
        self.normal = normal
        self.lever = lever
        self.offset_from_plane_body = offset_from_plane_body
        self._rows = rows
        self._cs = contacts
        self._n_free = n_free
        self._blocks: tuple[FloatArray, NDArray[np.bool_]] | None = None  # values, known
        self._y_norm: FloatArray | None = None

    @property
    def n_free(self) -> int:
        """Number of free bodies of the coordinates ``q`` (6 each)."""
        return self._rows.shape[1] // 6 if self._rows is not None else int(self._n_free or 0)

    @property
    def rows(self) -> FloatArray:
        """``∂g/∂q`` of every contact, shape (C, 6·n_free)."""
        if self._rows is None:
            self._rows = self.rows_of(np.arange(self.gap.size))
        return self._rows

    def blocks_of(self, index: NDArray[np.intp]) -> FloatArray:
        """``∂g/∂q`` of the contacts ``index`` with respect to their point body's
        coordinates (``[:, 0]``) and their plane body's (``[:, 1]``), shape
        (len(index), 2, 6) [1 per m of translation, m per rad of rotation]: the module
        docstring's derivatives.  Each contact's are computed once (a solve step asks
        for overlapping sets: the closed contacts' gradient and Hessian, the
        activation step's reach)."""
        cs = self._cs
        if cs is None:
            raise ValueError("kinematics built from rows have no blocks")
        if self._blocks is None:
            self._blocks = (np.empty((self.gap.size, 2, 6)), np.zeros(self.gap.size, bool))
        blocks, known = self._blocks
        missing = index[~known[index]]
        if missing.size:
            blocks[missing] = _blocks(cs, missing, self.normal[missing], self.lever[missing],
                                      self.offset_from_plane_body[missing])
            known[missing] = True
        return blocks[index]

    def rows_of(self, index: NDArray[np.intp]) -> FloatArray:
        """``∂g/∂q`` of the contacts ``index``, shape (len(index), 6·n_free)."""
        if self._rows is not None:
            return self._rows[index]
        cs = self._cs
        assert cs is not None  # the constructor's check
        return _rows_from_blocks(cs.point_body[index], cs.plane_body[index],
                                 self.blocks_of(index), self.n_free)

    def within_reach(self, step: FloatArray) -> NDArray[np.intp]:
        """The contacts whose linear gap change along ``step`` (shape (6·n_free,)) can
        reach their gap: the closed ones, and the open ones the step may close.

        ``|∂g/∂q · step| ≤ |δr_A| + |δφ_A| |a| + |δr_B| + |δφ_B| |y|`` (for a cylinder
        too, whose ``|p| ≤ |y|``), each body's translation and rotation taken from the
        step; a contact whose gap exceeds that bound stays open to first order.  The
        same bound with the largest body moves and levers is tried first: a step far
        short of the nearest contact (most of a solve's) needs no per-contact bound.
        """
        cs = self._cs
        if cs is None:
            return np.arange(self.gap.size)  # rows given: no bodies to bound with
        nb = self.n_free
        moves = np.zeros((nb + 1, 2))  # per body |δr|, |δφ|; row n_free: the fixed one
        q = step.reshape(nb, 2, 3)
        moves[:nb] = np.sqrt(np.einsum("bki,bki->bk", q, q))
        t_max, r_max = moves.max(axis=0).tolist()
        if self.gap.min() > self.largest_gap_change(t_max, r_max):
            return _NONE
        y_norm = self._y_norms()
        point, plane = moves[cs.point_body], moves[cs.plane_body]
        reach = (point[:, 0] + point[:, 1] * cs.point_radius + plane[:, 0]
                 + plane[:, 1] * y_norm)
        return np.flatnonzero(self.gap <= reach)

    def largest_gap_change(self, translation_m: float, rotation_rad: float) -> float:
        """A bound on every contact's linear gap change [m] along a step that moves no
        body by more than ``translation_m`` nor turns one by more than
        ``rotation_rad``: :meth:`within_reach`'s bound with the longest levers."""
        cs = self._cs
        if cs is None:
            return math.inf  # rows given: no levers to bound with
        y_max = float(self._y_norms().max()) if self.gap.size else 0.0
        return 2.0 * translation_m + rotation_rad * (cs.point_radius_max + y_max)

    def _y_norms(self) -> FloatArray:
        """``|y|`` of every contact [m], computed once."""
        if self._y_norm is None:
            y = self.offset_from_plane_body
            self._y_norm = np.sqrt(np.einsum("ci,ci->c", y, y))
        return self._y_norm

    def gap_change(self, step: FloatArray, index: NDArray[np.intp]) -> FloatArray:
        """``∂g/∂q · step`` of the contacts ``index`` [m]: their gaps' linear change
        along a step of the coordinates (shape (6·n_free,))."""
        if self._rows is not None:
            return self._rows[index] @ step
        cs, nb = self._cs, self.n_free
        assert cs is not None
        moves = np.zeros((nb + 1, 6))  # row n_free: the fixed body, which does not move
        moves[:nb] = step.reshape(nb, 6)
        blk = self.blocks_of(index)
        return (np.einsum("ck,ck->c", blk[:, 0], moves[cs.point_body[index]])
                + np.einsum("ck,ck->c", blk[:, 1], moves[cs.plane_body[index]]))


#: No contacts (an index array).
_NONE = np.zeros(0, dtype=np.intp)


def _blocks(cs: ContactSet, index: NDArray[np.intp], n: FloatArray, a: FloatArray,
            y: FloatArray) -> FloatArray:
    """:meth:`ContactKinematics.blocks_of` of the contacts ``index``, whose normals,
    levers and offsets are ``n``, ``a``, ``y``."""
    blk = _plane_blocks(n, a, y)
    cyl = None if cs.cylinder is None else np.flatnonzero(cs.cylinder[index])
    if cyl is not None and cyl.size:
        # ∂g/∂q = σ/(2ρ) (2 y·∂y/∂q − 2 p ∂p/∂q), ∂p/∂q the plane's blocks above.
        yc = y[cyl]
        p = np.einsum("ci,ci->c", n[cyl], yc)
        scale = cs.cylinder[index[cyl]] / (2.0 * _axis_distance(yc, p))
        blk[cyl] = scale[:, None, None] * (_squared_distance_blocks(a[cyl], yc)
                                           - 2.0 * p[:, None, None] * blk[cyl])
    return blk


def _plane_blocks(n: FloatArray, a: FloatArray, y: FloatArray) -> FloatArray:
    """``∂(n·y)/∂q`` per contact as its point body's and plane body's blocks, shape
    (C, 2, 6), for any direction ``n`` fixed in the plane body (the module docstring's
    first derivatives)."""
    blk = np.empty((n.shape[0], 2, 6))
    blk[:, 0, :3] = n
    blk[:, 1, :3] = -n
    # a × n and n × y in one row-wise product
    blk[:, :, 3:] = cross_rows(np.stack((a, n), axis=1), np.stack((n, y), axis=1))
    return blk


def _squared_distance_blocks(a: FloatArray, y: FloatArray) -> FloatArray:
    """``∂|y|²/∂q = 2 y·∂y/∂q`` as blocks, shape (C, 2, 6) (``y`` does not turn with the
    plane body)."""
    blk = np.zeros((y.shape[0], 2, 6))
    blk[:, 0, :3] = 2.0 * y
    blk[:, 0, 3:] = 2.0 * cross_rows(a, y)
    blk[:, 1, :3] = -(2.0 * y)
    return blk


def _rows_from_blocks(point_body: NDArray[np.intp], plane_body: NDArray[np.intp],
                      blocks: FloatArray, nb: int) -> FloatArray:
    """Dense rows, shape (C, 6·nb), of per-contact blocks (C, 2, 6)."""
    C = blocks.shape[0]
    k = np.arange(C)
    # A contact's two bodies differ, so each block is written once: assigned, not
    # added (a fancy-indexed ``+=`` gathers, adds and scatters).
    rows = np.zeros((C, nb + 1, 6))
    rows[k, point_body] = blocks[:, 0]
    rows[k, plane_body] = blocks[:, 1]
    return rows[:, :nb].reshape(C, 6 * nb)


def with_fixed_body(rotations: FloatArray) -> FloatArray:
    """Body → world rotations with the fixed body's (the identity) appended, shape
    (n_free + 1, 3, 3): a body index ``n_free`` is the fixed body."""
    nb = rotations.shape[0]
    out = np.empty((nb + 1, 3, 3))
    out[:nb] = rotations
    out[nb] = _EYE3
    return out


def contact_kinematics(cs: ContactSet, positions: FloatArray,
                       rotations: FloatArray) -> ContactKinematics:
    """Gaps of every contact, with their derivatives on demand.

    Parameters
    ----------
    cs : ContactSet
    positions : ndarray, shape (n_free, 3)
        Body origins [m].
    rotations : ndarray, shape (n_free, 3, 3)
        Body → world rotations.
    """
    nb = positions.shape[0]
    r_full = np.zeros((nb + 1, 3))
    r_full[:nb] = positions
    R_full = with_fixed_body(rotations)
    # Every point and normal turned by each body's rotation, then each one's own
    # picked: a product over the bodies costs less than gathering a matrix per contact.
    Rt = R_full.transpose(0, 2, 1)
    a = (cs.point_local @ Rt)[cs.point_body, cs.index]
    n = (cs.normal_local @ Rt)[cs.plane_body, cs.index]
    y = r_full[cs.point_body] + a - r_full[cs.plane_body]
    p = np.einsum("ci,ci->c", n, y)
    if cs.cylinder is None:
        gap = p - cs.offset
    else:
        # Both kinds' gaps for every contact, each kept where it applies: cheaper than
        # picking the cylinders out and putting them back.
        gap = np.where(cs.cylinder == 0.0, p, cs.cylinder * _axis_distance(y, p))
        gap -= cs.signed_offset
    return ContactKinematics(gap, n, a, y, contacts=cs, n_free=nb)


def _axis_distance(y: FloatArray, p: FloatArray) -> FloatArray:
    """``ρ = √(|y|² − p²)`` [m] (clamped above 0: the axis itself is never reached by a
    contact point, whose radius is the carpal's or the opening's)."""
    return np.sqrt(np.maximum(np.einsum("ci,ci->c", y, y) - p * p, 1e-24))


def plane_rows(point_body: NDArray[np.intp], plane_body: NDArray[np.intp], n: FloatArray,
               a: FloatArray, y: FloatArray, nb: int) -> FloatArray:
    """``∂(n·y)/∂q`` per contact, shape (C, 6·nb), for any direction ``n`` (C, 3) fixed
    in the plane body (a normal, or a tangent for friction)."""
    return _rows_from_blocks(point_body, plane_body, _plane_blocks(n, a, y), nb)


def _s_rows_of(point_body: NDArray[np.intp], plane_body: NDArray[np.intp], a: FloatArray,
               y: FloatArray, p: FloatArray, prows: FloatArray, nb: int) -> FloatArray:
    """``∂s/∂q = 2 y·∂y/∂q − 2 p ∂p/∂q``, shape (C, 6·nb) (``prows``: ``∂p/∂q``)."""
    return (_rows_from_blocks(point_body, plane_body, _squared_distance_blocks(a, y), nb)
            - 2.0 * p[:, None] * prows)


def push_directions(cs: ContactSet, ck: ContactKinematics) -> FloatArray:
    """World direction of each contact's force on its point, shape (C, 3): the plane's
    normal, or ``σ`` times the cylinder's radial direction at the point."""
    out = ck.normal.copy()
    if cs.cylinder is not None:
        cyl = np.flatnonzero(cs.cylinder)
        if cyl.size:
            y, n = ck.offset_from_plane_body[cyl], ck.normal[cyl]
            p = np.einsum("ci,ci->c", n, y)
            radial = y - p[:, None] * n
            out[cyl] = (cs.cylinder[cyl] / _axis_distance(y, p))[:, None] * radial
    return out


def no_contact_kinematics(n_free: int) -> ContactKinematics:
    """The :class:`ContactKinematics` of an empty contact set (no arithmetic)."""
    z = np.zeros((0, 3))
    return ContactKinematics(np.zeros(0), z, z, z, np.zeros((0, 6 * n_free)))


def face_weights(cs: ContactSet, ck: ContactKinematics
                 ) -> tuple[FloatArray, FloatArray, FloatArray] | None:
    """The finite faces' weight of every contact point and its derivatives in ``s``.

    ``s = |y|² − (n·y)²`` is the squared distance of the point from the plane body's
    z axis (the face's axis: every plate normal is ±z of its body), ``ρ = √s``; the
    weight is ``w = S((R − ρ)/b)`` with the smoothstep ``S(t) = 3t² − 2t³`` on
    ``[0, 1]`` (0 below, 1 above): full force inside ``R − b``, none outside the face
    radius ``R``, C¹ in between.  Returns ``(w, ∂w/∂s, ∂²w/∂s²)``, shape (C,) each, or
    None for infinite planes.
    """
    if cs.face_radius is None:
        return None
    y, n = ck.offset_from_plane_body, ck.normal
    q = np.einsum("ci,ci->c", n, y)
    s = np.maximum(np.einsum("ci,ci->c", y, y) - q * q, 0.0)
    rho = np.sqrt(s)
    b = cs.face_band_m
    x = (cs.face_radius - rho) / b
    t = np.clip(x, 0.0, 1.0)
    w = t * t * (3.0 - 2.0 * t)
    band = (x > 0.0) & (x < 1.0)
    d1 = np.where(band, 6.0 * t * (1.0 - t), 0.0)  # dS/dt
    d2 = np.where(band, 6.0 - 12.0 * t, 0.0)  # d²S/dt²
    r = np.where(band, rho, 1.0)  # ρ > R − b > 0 in the band
    w_s = -d1 / (2.0 * b * r)
    w_ss = d2 / (4.0 * b * b * r * r) + d1 / (4.0 * b * r ** 3)
    return w, w_s, w_ss


def contact_forces(cs: ContactSet, gap: FloatArray,
                   weight: FloatArray | None = None) -> FloatArray:
    """Contact force magnitudes ``w·k_c·max(0, −g)`` [N], shape (C,) (``w`` the face
    weight, 1 for infinite planes)."""
    f = cs.stiffness * np.maximum(-gap, 0.0)
    return f if weight is None else weight * f


def contact_energy(cs: ContactSet, gap: FloatArray,
                   weight: FloatArray | None = None) -> float:
    """Penalty energy ``Σ ½ w k_c min(0, g)²`` [J]."""
    pen = np.minimum(gap, 0.0)
    if weight is None:
        return 0.5 * cs.stiffness * float(pen @ pen)
    return 0.5 * cs.stiffness * float((weight * pen) @ pen)


def _s_rows(cs: ContactSet, ck: ContactKinematics, n_free: int) -> FloatArray:
    """``∂s/∂q`` of :func:`face_weights`' ``s``, shape (C, 6·n_free):
    ``2 y·∂y/∂q − 2 (n·y) ∂g/∂q``."""
    y = ck.offset_from_plane_body
    q = np.einsum("ci,ci->c", ck.normal, y)
    return _s_rows_of(cs.point_body, cs.plane_body, ck.lever, y, q, ck.rows, n_free)


def contact_gradient(ck: ContactKinematics, forces: FloatArray,
                     cs: ContactSet | None = None,
                     weights: tuple[FloatArray, FloatArray, FloatArray] | None = None
                     ) -> FloatArray:
    """``∂V_c/∂q = −Σ f ∂g/∂q`` (+ ``Σ ½ k_c min(0, g)² ∂w/∂s ∂s/∂q`` with finite
    faces: ``cs`` and ``weights`` from :func:`face_weights`), shape (6·n_free,)."""
    act = np.flatnonzero(forces)
    g = -(forces[act] @ ck.rows_of(act)) if act.size else np.zeros(6 * ck.n_free)
    if weights is not None and cs is not None:
        pen = np.minimum(ck.gap, 0.0)
        c = 0.5 * cs.stiffness * pen * pen * weights[1]
        if np.any(c != 0.0):
            g += c @ _s_rows(cs, ck, ck.n_free)
    return g


def contact_hessian(cs: ContactSet, ck: ContactKinematics, forces: FloatArray,
                    n_free: int,
                    weights: tuple[FloatArray, FloatArray, FloatArray] | None = None
                    ) -> FloatArray:
    """Exact ``∂²V_c/∂q²`` over the active contacts, shape (6·n_free, 6·n_free).

    ``k_c ∇g ∇gᵀ − f ∇²g`` summed over contacts with ``g < 0``.  With finite faces
    (``weights`` from :func:`face_weights`, ``p = min(0, g)``) the term
    ``½ k_c w(s) p²`` adds, with ``∇²s = 2 J_yᵀJ_y + 2 Y_A − 2 ∇g∇gᵀ − 2 (n·y) ∇²g``
    (``Y_A = ½(y aᵀ + a yᵀ) − (y·a) I`` on the point body's rotation)::

        k_c w ∇g∇gᵀ + k_c p ∂w/∂s (∇g∇sᵀ + ∇s∇gᵀ) + ½ k_c p² (∂²w/∂s² ∇s∇sᵀ + ∂w/∂s ∇²s)
    """
    nb = n_free
    act = np.flatnonzero(forces > 0.0)
    H = np.zeros((nb + 1, 6, nb + 1, 6))
    if act.size:
        kc = cs.stiffness
        rows = ck.rows_of(act)
        f = forces[act]
        n, a, y = ck.normal[act], ck.lever[act], ck.offset_from_plane_body[act]
        A, B = cs.point_body[act], cs.plane_body[act]
        na = np.einsum("ci,ci->c", n, a)
        ny = np.einsum("ci,ci->c", n, y)
        Hf = H[:nb, :, :nb, :].reshape(6 * nb, 6 * nb)
        if weights is None:
            Hf += kc * (rows.T @ rows)
            coef = -f
        else:
            w, w_s, w_ss = (x[act] for x in weights)
            p = np.minimum(ck.gap[act], 0.0)
            p2 = p * p
            Hf += (rows.T * (kc * w - kc * p2 * w_s)) @ rows
            coef = -f - kc * p2 * w_s * ny
            banded = np.flatnonzero(w_s != 0.0)
            if banded.size:
                sub = dataclasses.replace(
                    cs, pair=cs.pair[act][banded], point_body=A[banded],
                    plane_body=B[banded], point_local=cs.point_local[act][banded],
                    normal_local=cs.normal_local[act][banded], offset=cs.offset[act][banded])
                ck_b = ContactKinematics(ck.gap[act][banded], n[banded], a[banded],
                                         y[banded], rows[banded])
                srows = _s_rows(sub, ck_b, nb)
                rb = rows[banded]
                cross = kc * p[banded] * w_s[banded]
                Hf += (rb.T * cross) @ srows + (srows.T * cross) @ rb
                Hf += (srows.T * (0.5 * kc * p2[banded] * w_ss[banded])) @ srows
                # k_c p² ∂w/∂s (J_yᵀJ_y + Y_A): J_y = [I, −[a]×] at A, [−I, 0] at B.
                for c in banded.tolist():
                    Jy = np.zeros((3, nb + 1, 6))
                    Jy[:, A[c], :3] += _EYE3
                    Jy[:, A[c], 3:] -= skew(a[c])
                    Jy[:, B[c], :3] -= _EYE3
                    Jyf = Jy[:, :nb].reshape(3, 6 * nb)
                    m = kc * p2[c] * w_s[c]
                    Hf += m * (Jyf.T @ Jyf)
                    if A[c] < nb:
                        o = 6 * A[c] + 3
                        ya = np.outer(y[c], a[c])
                        Hf[o:o + 3, o:o + 3] += m * (0.5 * (ya + ya.T)
                                                     - float(y[c] @ a[c]) * _EYE3)
        if cs.cylinder is not None:
            coef = _cylinder_hessian(cs, ck, act, f, coef, Hf, nb)
        H[:nb, :, :nb, :] = Hf.reshape(nb, 6, nb, 6)
        add_plane_curvature(H, A, B, n, a, y, coef, na, ny)
    return H[:nb, :, :nb, :].reshape(6 * nb, 6 * nb)


def add_plane_curvature(H: FloatArray, A: NDArray[np.intp], B: NDArray[np.intp],
                        n: FloatArray, a: FloatArray, y: FloatArray, coef: FloatArray,
                        na: FloatArray | None = None, ny: FloatArray | None = None) -> None:
    """Add ``Σ coef ∇²(n·y)`` (the module docstring's second derivatives) to ``H``.

    ``H`` has shape (n_free + 1, 6, n_free + 1, 6) (the last body is the fixed one,
    dropped by the caller); ``n`` (C, 3) is any direction fixed in body B (a plane's
    normal, or a friction tangent), ``a`` the levers, ``y = x − r_B``, ``coef`` (C,);
    ``na``, ``ny`` are ``n·a`` and ``n·y`` when the caller has them.
    """
    if na is None:
        na = np.einsum("ci,ci->c", n, a)
    if ny is None:
        ny = np.einsum("ci,ci->c", n, y)
    outer_na = n[:, :, None] * a[:, None, :]
    outer_ny = y[:, :, None] * n[:, None, :]
    haa = 0.5 * (outer_na + outer_na.transpose(0, 2, 1)) - na[:, None, None] * _EYE3
    hbb = 0.5 * (outer_ny + outer_ny.transpose(0, 2, 1)) - ny[:, None, None] * _EYE3
    nx = skew(n)
    hba = na[:, None, None] * _EYE3 - a[:, :, None] * n[:, None, :]
    w = coef[:, None, None]
    # Every contact's eight 3×3 blocks in one scattered sum: H as (body, translation
    # or rotation, 3, body, translation or rotation, 3).  Rows: the (φ_A, φ_A) and
    # (φ_B, φ_B) blocks, then (φ_B, r_A), (φ_B, r_B), (φ_B, φ_A) and their transposes.
    rot, tr = 1, 0
    w_nx, w_hba = w * nx, w * hba
    values = np.concatenate((w * haa, w * hbb, w_nx, -w_nx, w_hba,
                             w_nx.transpose(0, 2, 1), -w_nx.transpose(0, 2, 1),
                             w_hba.transpose(0, 2, 1)))
    rows = np.concatenate((A, B, B, B, B, A, B, A))
    cols = np.concatenate((A, B, A, B, A, B, B, B))
    kinds = np.repeat(np.array([[rot, rot], [rot, rot], [rot, tr], [rot, tr], [rot, rot],
                                [tr, rot], [tr, rot], [rot, rot]]), A.size, axis=0)
    nb1 = H.shape[0]
    np.add.at(H.reshape(nb1, 2, 3, nb1, 2, 3),
              (rows, kinds[:, 0], slice(None), cols, kinds[:, 1], slice(None)), values)


def _cylinder_hessian(cs: ContactSet, ck: ContactKinematics, act: NDArray[np.intp],
                      f: FloatArray, coef: FloatArray, Hf: FloatArray, nb: int
                      ) -> FloatArray:
    """Add the curvature of the active point-on-cylinder contacts to ``Hf`` (the
    module docstring's ``∇²g`` times ``−f``, but for its ``∇²p`` part) and return the
    coefficients of the plane-curvature blocks (``−f`` for planes, ``f σ p/ρ`` for
    cylinders, whose ``−2 p ∇²p`` term in ``∇²s`` has the plane's blocks)."""
    sel = np.flatnonzero(cs.cylinder[act])
    if not sel.size:
        return coef
    coef = coef.copy()
    ci = act[sel]
    sigma = cs.cylinder[ci]
    n, a, y = ck.normal[ci], ck.lever[ci], ck.offset_from_plane_body[ci]
    A, B = cs.point_body[ci], cs.plane_body[ci]
    p = np.einsum("ci,ci->c", n, y)
    rho = _axis_distance(y, p)
    fk = f[sel]
    m = -fk * sigma / (2.0 * rho)
    prows = plane_rows(A, B, n, a, y, nb)
    grows = ck.rows_of(ci)
    Hf += (grows.T * (fk * sigma / rho)) @ grows - (prows.T * (2.0 * m)) @ prows
    for j in range(sel.size):
        Jy = np.zeros((3, nb + 1, 6))
        Jy[:, A[j], :3] += _EYE3
        Jy[:, A[j], 3:] -= skew(a[j])
        Jy[:, B[j], :3] -= _EYE3
        Jyf = Jy[:, :nb].reshape(3, 6 * nb)
        Hf += 2.0 * m[j] * (Jyf.T @ Jyf)
        if A[j] < nb:
            o = 6 * A[j] + 3
            ya = np.outer(y[j], a[j])
            Hf[o:o + 3, o:o + 3] += 2.0 * m[j] * (0.5 * (ya + ya.T) - float(y[j] @ a[j]) * _EYE3)
    coef[sel] = fk * sigma * p / rho
    return coef


# -- contact sets from body shapes ------------------------------------------------


def section_points(section: str, width_m: float, z_m: float, count: int,
                   corner_angle_deg: float = 45.0) -> FloatArray:
    """Points on the outline of a body's cross-section at height ``z_m`` (its frame).

    Parameters
    ----------
    section : {"round", "square"}
        ``round``: a circle of diameter ``width_m`` sampled at ``count`` points (the
        first on +x); ``square``: the four corners of a square of side ``width_m``,
        the first at ``corner_angle_deg`` from +x (45: edges along x and y).
    width_m : float
    z_m : float
    count : int
        Points on a round outline (≥ 3).
    corner_angle_deg : float

    Returns
    -------
    ndarray, shape (P, 3)  [m]
    """
    h = 0.5 * width_m
    if section == "square":
        t = math.radians(corner_angle_deg) + 0.5 * math.pi * np.arange(4)
        xy = h * math.sqrt(2.0) * np.column_stack((np.cos(t), np.sin(t)))
    elif section == "round":
        if count < 3:
            raise ValueError(f"a round outline needs at least 3 points, got {count}")
        t = 2.0 * math.pi * np.arange(count) / count
        xy = h * np.column_stack((np.cos(t), np.sin(t)))
    else:
        raise ValueError(f"section must be 'round' or 'square', got {section!r}")
    return np.column_stack((xy, np.full(len(xy), z_m)))


def contacts_from_shapes(spec: ContactSpec, body_index: dict[str, int],
                         n_free: int) -> ContactSet:
    """The contact set of the three bodies from their shapes.

    * ``<palm>-<forearm>``: the rim of each plate's inner face against the other
      plate's inner face (both ways, so that a tilt onto either edge is caught);
    * ``carpal-<plate>``: the outline of the carpal's end face on that plate's side
      against the plate's far face (the carpal reaches into a pocket in the plate,
      Δh > 0, and its end stops on the pocket's bottom); for a plate with a
      through-opening (``opening_diameter_m`` > 0) no far face, but the opening's wall:
      its edge at the plate's inner face (``rim_points`` points) against the carpal's
      round side, and the carpal's end outline against the wall.  Both are infinite
      cylinders (as the faces are infinite planes): the edge lies along the carpal's
      side and its end inside the opening while the carpal spans the gap between the
      plates, which its height h_c does by a wide margin in Table 2's mechanism.

    Parameters
    ----------
    spec : ContactSpec
        Shapes (Table 2), section reading, penalty stiffness, outline sampling.
    body_index : dict
        Free-body name → index; the fixed body is absent (index ``n_free``).
    n_free : int
    """
    section, rim_points, carpal = spec.section, spec.rim_points, spec.carpal
    names: list[str] = []
    rows: list[tuple[int, int, int, FloatArray, FloatArray, float, float, float]] = []
    radius = {plate.body: 0.5 * plate.width_m for plate in spec.plates}

    def add(name: str, point_body: str, points: FloatArray, plane_body: str,
            normal_z: float, offset: float, sigma: float = 0.0) -> None:
        if name not in names:
            names.append(name)
        pb, qb = body_index.get(point_body, n_free), body_index.get(plane_body, n_free)
        normal = np.array([0.0, 0.0, normal_z])
        # A face's radius for finite faces (a cylinder has no face: weight 1).
        face = radius.get(plane_body, math.inf) if sigma == 0.0 else math.inf
        for p in points:
            rows.append((names.index(name), pb, qb, p, normal, offset, sigma, face))

    first, second = spec.plates
    for a, b in ((second, first), (first, second)):
        rim = section_points(section, a.width_m, a.inner_face_z_m, rim_points,
                             a.corner_angle_deg)
        add(f"{second.body}-{first.body}", a.body, rim, b.body, b.facing,
            b.facing * b.inner_face_z_m)
    for plate in spec.plates:
        # The end of the carpal on this plate's side: −h_c/2 for the forearm (+z facing).
        z_end = -plate.facing * 0.5 * carpal.height_m
        end = section_points(section, carpal.width_m, z_end, rim_points,
                             carpal.corner_angle_deg)
        pair = f"{carpal.body}-{plate.body}"
        if plate.opening_diameter_m == 0.0:
            add(pair, carpal.body, end, plate.body, plate.facing,
                plate.facing * plate.outer_face_z_m)
            continue
        edge = section_points("round", plate.opening_diameter_m, plate.inner_face_z_m,
                              rim_points)
        add(pair, plate.body, edge, carpal.body, 1.0, 0.5 * carpal.width_m, 1.0)
        add(pair, carpal.body, end, plate.body, 1.0, 0.5 * plate.opening_diameter_m, -1.0)
    cylinder = np.array([r[6] for r in rows], dtype=float)
    return ContactSet(
        pair_names=tuple(names),
        pair=np.array([r[0] for r in rows], dtype=np.intp),
        point_body=np.array([r[1] for r in rows], dtype=np.intp),
        plane_body=np.array([r[2] for r in rows], dtype=np.intp),
        point_local=np.array([r[3] for r in rows]).reshape(-1, 3),
        normal_local=np.array([r[4] for r in rows]).reshape(-1, 3),
        offset=np.array([r[5] for r in rows], dtype=float),
        stiffness=spec.stiffness_N_per_m,
        face_radius=(None if spec.face_band_m is None else
                     np.array([r[7] for r in rows], dtype=float)),
        face_band_m=0.0 if spec.face_band_m is None else spec.face_band_m,
        cylinder=cylinder if np.any(cylinder) else None,
        friction_coefficient=spec.friction_coefficient,
        friction_slip_m=spec.friction_slip_m,
    )
