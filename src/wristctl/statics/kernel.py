"""The statics solve as one compiled kernel (numba), over flat arrays.

The same mathematics as :mod:`wristctl.statics.energy`, :mod:`wristctl.statics.contact`
and :mod:`wristctl.statics.solver` (which stay the reference, selected with
``WRISTCTL_STATICS=numpy``): energy, exact gradient and Hessian of the tension-only
elements, gravity, the wrench and the body-contact penalty; Newton with the
active-set step, the regularisation, the step caps, the Armijo line search and the
saddle escape; the condensed palm stiffness.  A Newton iteration of the reference
spends almost all its time dispatching ~180 small numpy calls; here it is a few
thousand floating-point operations.

Everything is plain loops over ``float64``/``int64``/``bool`` arrays: no numpy.linalg
(the 12×12 systems are solved by the LU, Cholesky and Jacobi routines below), so the
kernel needs neither scipy's LAPACK bindings at compile time nor more than one type
signature per function.  Errors come back as status codes (``STATUS_*``) that the
front end (:mod:`wristctl.statics.backend`) turns into the reference's exceptions.

Compile cost: every function is ``cache=True``; the solve entry point and the
evaluation entry points used by tests and tools are separate dispatchers, so a
process that only solves compiles (or loads) only the solve.

Arrays of a model (:func:`pack` builds them once per geometry as two flat buffers,
:func:`_unpack` views them), in this order::

    end_body (2E,) int64, end_local (2E, 3), stiffness (E,), compressive (E,) bool,
    mass (nb,), com_local (nb, 3), c_point_body (C,) int64, c_plane_body (C,) int64,
    c_point_local (C, 3), c_normal_local (C, 3), c_offset (C,), max_tension (E,),
    c_cylinder (C,)

and the scalars ``palm`` (index of the palm) and ``kc`` (contact stiffness [N/m]).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from wristctl.statics.solver import MAX_ROTATION_STEP_RAD, MAX_TRANSLATION_STEP_M

STATUS_OK = 0
STATUS_NON_FINITE = 1
STATUS_SADDLE = 2
STATUS_LINE_SEARCH = 3
STATUS_NO_CONVERGENCE = 4
STATUS_REGULARISATION = 5

# The reference solver's constants (solver.py), repeated as literals so that numba
# freezes them into the compiled code.
_ARMIJO = 1e-4
_MAX_BACKTRACKS = 40
_MAX_ACTIVATION_ROUNDS = 4
_MAX_SADDLE_ESCAPES = 3
_EPS = 2.220446049250313e-16
_MT = MAX_TRANSLATION_STEP_M
_MR = MAX_ROTATION_STEP_RAD


# -- small dense linear algebra --------------------------------------------------


@njit(cache=True, error_model="numpy")
def _lu_solve(A, b):
    """Solve ``A x = b`` by LU with partial pivoting; ``ok`` False on an exact zero pivot
    (where LAPACK's ``dgesv``, and so ``np.linalg.solve``, reports a singular matrix)."""
    n = A.shape[0]
    M = A.copy()
    x = b.copy()
    for k in range(n):
        p = k
        best = abs(M[k, k])
        for i in range(k + 1, n):
            v = abs(M[i, k])
            if v > best:
                best = v
                p = i
        if M[p, k] == 0.0:
            return x, False
        if p != k:
            for j in range(n):
                t = M[k, j]
                M[k, j] = M[p, j]
                M[p, j] = t
            t = x[k]
            x[k] = x[p]
            x[p] = t
        piv = M[k, k]
        for i in range(k + 1, n):
            f = M[i, k] / piv
            if f != 0.0:
                for j in range(k + 1, n):
                    M[i, j] -= f * M[k, j]
                x[i] -= f * x[k]
    for k in range(n - 1, -1, -1):
        s = x[k]
        for j in range(k + 1, n):
            s -= M[k, j] * x[j]
        x[k] = s / M[k, k]
    return x, True


@njit(cache=True, error_model="numpy")
def _dot(a, b):
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i] * b[i]
    return s


@njit(cache=True, error_model="numpy")
def _scaled(x, s):
    """``s x`` (a loop: array arithmetic would compile a ufunc per operator)."""
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        out[i] = s * x[i]
    return out


@njit(cache=True, error_model="numpy")
def _symmetric_eigen(A):
    """Smallest and largest eigenvalue of a symmetric matrix and the smallest's unit
    eigenvector, by cyclic Jacobi rotations (to rounding for the 12×12 Hessians)."""
    n = A.shape[0]
    M = A.copy()
    V = np.eye(n)
    for _sweep in range(100):
        off = 0.0
        scale = 0.0
        for i in range(n):
            scale += M[i, i] * M[i, i]
            for j in range(i + 1, n):
                off += M[i, j] * M[i, j]
        if off <= 1e-30 * scale or off == 0.0:
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = M[p, q]
                if apq == 0.0:
                    continue
                theta = (M[q, q] - M[p, p]) / (2.0 * apq)
                t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):
                    mkp = M[k, p]
                    mkq = M[k, q]
                    M[k, p] = c * mkp - s * mkq
                    M[k, q] = s * mkp + c * mkq
                for k in range(n):
                    mpk = M[p, k]
                    mqk = M[q, k]
                    M[p, k] = c * mpk - s * mqk
                    M[q, k] = s * mpk + c * mqk
                for k in range(n):
                    vkp = V[k, p]
                    vkq = V[k, q]
                    V[k, p] = c * vkp - s * vkq
                    V[k, q] = s * vkp + c * vkq
    lo = 0
    hi = 0
    for i in range(n):
        if M[i, i] < M[lo, lo]:
            lo = i
        if M[i, i] > M[hi, hi]:
            hi = i
    vec = np.empty(n)
    for k in range(n):
        vec[k] = V[k, lo]
    return M[lo, lo], M[hi, hi], vec


# -- energy and derivatives ------------------------------------------------------


def ev_size(nb, E, C):
    """Length of a flat evaluation buffer (:func:`_ev_views`) for ``nb`` free bodies,
    ``E`` elements and ``C`` contact points (plain Python and compiled)."""
    n = 6 * nb
    return n + 19 * E + 9 * nb + 11 * C + C * n


_ev_size = njit(cache=True)(ev_size)


@njit(cache=True, error_model="numpy")
def _ev_views(evb, nb, E, C):
    """The fields of a flat evaluation buffer as views, in :func:`layout` order:
    ``(grad, ends, arms, L, stretch, T, u, k_act, M, gap, normal, lever, y, rows,
    fc)``, the arrays of :class:`~wristctl.statics.energy.Evaluation` and
    :class:`~wristctl.statics.contact.ContactKinematics`.

    One buffer instead of 15 arrays: one allocation per evaluation (none for the line
    search's trial points, which reuse one), and one array instead of a 16-tuple of
    them passed between the compiled functions (numba's IR for a tuple of arrays,
    its reference counting included, grows with every element: compile time)."""
    n = 6 * nb
    o = 0
    grad = evb[o:o + n]
    o += n
    ends = evb[o:o + 6 * E].reshape((2 * E, 3))
    o += 6 * E
    arms = evb[o:o + 6 * E].reshape((2 * E, 3))
    o += 6 * E
    L = evb[o:o + E]
    o += E
    stretch = evb[o:o + E]
    o += E
    T = evb[o:o + E]
    o += E
    u = evb[o:o + 3 * E].reshape((E, 3))
    o += 3 * E
    k_act = evb[o:o + E]
    o += E
    M = evb[o:o + 9 * nb].reshape((nb, 3, 3))
    o += 9 * nb
    gap = evb[o:o + C]
    o += C
    normal = evb[o:o + 3 * C].reshape((C, 3))
    o += 3 * C
    lever = evb[o:o + 3 * C].reshape((C, 3))
    o += 3 * C
    y = evb[o:o + 3 * C].reshape((C, 3))
    o += 3 * C
    rows = evb[o:o + C * n].reshape((C, n))
    o += C * n
    fc = evb[o:o + C]
    return grad, ends, arms, L, stretch, T, u, k_act, M, gap, normal, lever, y, rows, fc


@njit(cache=True, error_model="numpy")
def _evaluate(arrays, palm, kc, r, R, rest, gravity, force, torque, evb):
    """Energy and gradient at one state, into the flat evaluation buffer ``evb``
    (:func:`_ev_views`, length :func:`ev_size`); returns the energy [J].

    The gradient costs a few hundred flops here, so unlike the reference the line
    search's trial points get one too (one function, one compiled specialisation).
    """
    end_body, end_local, stiffness, compressive, mass, com_local = (
        arrays[0], arrays[1], arrays[2], arrays[3], arrays[4], arrays[5])
    cpb, cqb, cpl, cnl, coff = arrays[6], arrays[7], arrays[8], arrays[9], arrays[10]
    max_tension, cyl = arrays[11], arrays[12]
    nb = r.shape[0]
    E = stiffness.shape[0]
    C = coff.shape[0]
    (grad, ends, arms, L, stretch, T, u, k_act, M, gap, normal, lever, y, rows,
     fc) = _ev_views(evb, nb, E, C)
    for i in range(2 * E):
        b = end_body[i]
        if b < nb:
            for j in range(3):
                arms[i, j] = (R[b, j, 0] * end_local[i, 0] + R[b, j, 1] * end_local[i, 1]
                              + R[b, j, 2] * end_local[i, 2])
                ends[i, j] = r[b, j] + arms[i, j]
        else:
            for j in range(3):
                arms[i, j] = end_local[i, j]
                ends[i, j] = end_local[i, j]
    elastic = 0.0
    for e in range(E):
        d0 = ends[E + e, 0] - ends[e, 0]
        d1 = ends[E + e, 1] - ends[e, 1]
        d2 = ends[E + e, 2] - ends[e, 2]
        le = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        L[e] = le
        s = le - rest[e]
        stretch[e] = s
        k = stiffness[e] if (s > 0.0 or compressive[e]) else 0.0
        t = k * s
        if t > max_tension[e]:
            # A capped tendon (energy.py): constant force, energy T_max (s − T_max/2k).
            t = max_tension[e]
            k_act[e] = 0.0
            T[e] = t
            elastic += 2.0 * t * (s - 0.5 * t / k)
        else:
            k_act[e] = k
            T[e] = t
            elastic += t * s
        lm = max(le, 1e-15)
        u[e, 0] = d0 / lm
        u[e, 1] = d1 / lm
        u[e, 2] = d2 / lm
    com_arm = np.empty((nb, 3))
    weight = np.empty((nb, 3))
    grav = 0.0
    for b in range(nb):
        for j in range(3):
            com_arm[b, j] = (R[b, j, 0] * com_local[b, 0] + R[b, j, 1] * com_local[b, 1]
                             + R[b, j, 2] * com_local[b, 2])
            weight[b, j] = mass[b] * gravity[j]
            grav += weight[b, j] * (r[b, j] + com_arm[b, j])
    energy = 0.5 * elastic - grav
    energy -= force[0] * r[palm, 0] + force[1] * r[palm, 1] + force[2] * r[palm, 2]
    # Contacts (contact.py): gap g = n·(x − r_B) − n₀·p₀.
    for c in range(C):
        for j in range(6 * nb):
            rows[c, j] = 0.0
    pen = 0.0
    for c in range(C):
        # In scalars (each array element stored once, nothing re-read): the same
        # operations in the same order as the per-component loops they replace.
        ia = cpb[c]
        ib = cqb[c]
        p0, p1, p2 = cpl[c, 0], cpl[c, 1], cpl[c, 2]
        q0, q1, q2 = cnl[c, 0], cnl[c, 1], cnl[c, 2]
        if ia < nb:
            a0 = R[ia, 0, 0] * p0 + R[ia, 0, 1] * p1 + R[ia, 0, 2] * p2
            a1 = R[ia, 1, 0] * p0 + R[ia, 1, 1] * p1 + R[ia, 1, 2] * p2
            a2 = R[ia, 2, 0] * p0 + R[ia, 2, 1] * p1 + R[ia, 2, 2] * p2
            ra0, ra1, ra2 = r[ia, 0], r[ia, 1], r[ia, 2]
        else:
            a0, a1, a2 = p0, p1, p2
            ra0, ra1, ra2 = 0.0, 0.0, 0.0
        if ib < nb:
            n0 = R[ib, 0, 0] * q0 + R[ib, 0, 1] * q1 + R[ib, 0, 2] * q2
            n1 = R[ib, 1, 0] * q0 + R[ib, 1, 1] * q1 + R[ib, 1, 2] * q2
            n2 = R[ib, 2, 0] * q0 + R[ib, 2, 1] * q1 + R[ib, 2, 2] * q2
            rb0, rb1, rb2 = r[ib, 0], r[ib, 1], r[ib, 2]
        else:
            n0, n1, n2 = q0, q1, q2
            rb0, rb1, rb2 = 0.0, 0.0, 0.0
        y0 = ra0 + a0 - rb0
        y1 = ra1 + a1 - rb1
        y2 = ra2 + a2 - rb2
        lever[c, 0], lever[c, 1], lever[c, 2] = a0, a1, a2
        normal[c, 0], normal[c, 1], normal[c, 2] = n0, n1, n2
        y[c, 0], y[c, 1], y[c, 2] = y0, y1, y2
        g = n0 * y0 + n1 * y1 + n2 * y2 - coff[c]
        gap[c] = g
        if ia < nb:
            rows[c, 6 * ia + 0] += n0
            rows[c, 6 * ia + 1] += n1
            rows[c, 6 * ia + 2] += n2
            rows[c, 6 * ia + 3] += a1 * n2 - a2 * n1
            rows[c, 6 * ia + 4] += a2 * n0 - a0 * n2
            rows[c, 6 * ia + 5] += a0 * n1 - a1 * n0
        if ib < nb:
            rows[c, 6 * ib + 0] -= n0
            rows[c, 6 * ib + 1] -= n1
            rows[c, 6 * ib + 2] -= n2
            rows[c, 6 * ib + 3] += n1 * y2 - n2 * y1
            rows[c, 6 * ib + 4] += n2 * y0 - n0 * y2
            rows[c, 6 * ib + 5] += n0 * y1 - n1 * y0
        sg = cyl[c]
        if sg != 0.0:
            # A point on a cylinder (contact.py): p = n·y, ρ = √(|y|² − p²),
            # g = σ (ρ − R), ∂g/∂q = σ (2 y·∂y/∂q − 2 p ∂p/∂q) / (2ρ); rows hold ∂p/∂q.
            pp = g + coff[c]
            rho = math.sqrt(max(y0 * y0 + y1 * y1 + y2 * y2 - pp * pp, 1e-24))
            g = sg * (rho - coff[c])
            gap[c] = g
            h = sg / rho
            if ia < nb:
                o = 6 * ia
                rows[c, o + 0] = h * (y0 - pp * rows[c, o + 0])
                rows[c, o + 1] = h * (y1 - pp * rows[c, o + 1])
                rows[c, o + 2] = h * (y2 - pp * rows[c, o + 2])
                rows[c, o + 3] = h * (a1 * y2 - a2 * y1 - pp * rows[c, o + 3])
                rows[c, o + 4] = h * (a2 * y0 - a0 * y2 - pp * rows[c, o + 4])
                rows[c, o + 5] = h * (a0 * y1 - a1 * y0 - pp * rows[c, o + 5])
            if ib < nb:
                o = 6 * ib
                rows[c, o + 0] = h * (-y0 - pp * rows[c, o + 0])
                rows[c, o + 1] = h * (-y1 - pp * rows[c, o + 1])
                rows[c, o + 2] = h * (-y2 - pp * rows[c, o + 2])
                for j in range(3, 6):
                    rows[c, o + j] = -h * pp * rows[c, o + j]
        fc[c] = kc * max(-g, 0.0)
        p = min(g, 0.0)
        pen += p * p
    if C > 0:
        energy += 0.5 * kc * pen
    for b in range(nb):
        for j in range(3):
            for k in range(3):
                M[b, j, k] = 0.0
    for j in range(6 * nb):
        grad[j] = 0.0
    for i in range(2 * E):
        b = end_body[i]
        if b >= nb:
            continue
        e = i if i < E else i - E
        sgn = -1.0 if i < E else 1.0
        for j in range(3):
            F = sgn * T[e] * u[e, j]
            grad[6 * b + j] += F
            for k in range(3):
                M[b, j, k] += F * arms[i, k]
    for b in range(nb):
        for j in range(3):
            grad[6 * b + j] -= weight[b, j]
            for k in range(3):
                M[b, j, k] -= weight[b, j] * com_arm[b, k]
        grad[6 * b + 3] = M[b, 2, 1] - M[b, 1, 2]
        grad[6 * b + 4] = M[b, 0, 2] - M[b, 2, 0]
        grad[6 * b + 5] = M[b, 1, 0] - M[b, 0, 1]
    for j in range(3):
        grad[6 * palm + j] -= force[j]
        grad[6 * palm + 3 + j] -= torque[j]
    for c in range(C):
        if fc[c] != 0.0:
            for j in range(6 * nb):
                grad[j] -= fc[c] * rows[c, j]
    return energy


@njit(cache=True, error_model="numpy")
def _hessian(arrays, kc, evb):
    """Exact Hessian of an evaluation (flat buffer ``evb``), energy.Evaluation.hessian."""
    end_body = arrays[0]
    cpb, cqb, coff, cyl = arrays[6], arrays[7], arrays[10], arrays[12]
    nb = arrays[4].shape[0]
    E = arrays[2].shape[0]
    (_g, _e, arms, L, _s, T, u, k_act, M, _gap, normal, lever, y, rows,
     fc) = _ev_views(evb, nb, E, arrays[10].shape[0])
    n = 6 * nb
    H = np.zeros((n, n))
    K = np.empty((3, 3))
    # G[side] = K B_side, B_side = sgn [I, −[a]×] the 3×6 block of the end's body;
    # H_(body_i, body_j) += B_iᵀ G_j = sgn_i [G_j; a_i × G_j] over the two ends.
    G = np.empty((2, 3, 6))
    for e in range(E):
        if k_act[e] == 0.0 and T[e] == 0.0:
            continue  # a slack element contributes nothing
        le = max(L[e], 1e-15)
        tl = T[e] / le
        for i in range(3):
            for j in range(3):
                K[i, j] = u[e, i] * u[e, j] * (k_act[e] - tl)
            K[i, i] += tl
        for side in range(2):
            i_end = e if side == 0 else E + e
            if end_body[i_end] >= nb:
                continue
            sg = -1.0 if side == 0 else 1.0
            a0, a1, a2 = arms[i_end, 0], arms[i_end, 1], arms[i_end, 2]
            for r in range(3):
                k0, k1, k2 = K[r, 0], K[r, 1], K[r, 2]
                G[side, r, 0] = sg * k0
                G[side, r, 1] = sg * k1
                G[side, r, 2] = sg * k2
                G[side, r, 3] = -sg * (k1 * a2 - k2 * a1)
                G[side, r, 4] = -sg * (k2 * a0 - k0 * a2)
                G[side, r, 5] = -sg * (k0 * a1 - k1 * a0)
        for si in range(2):
            i_end = e if si == 0 else E + e
            bi = end_body[i_end]
            if bi >= nb:
                continue
            sgi = -1.0 if si == 0 else 1.0
            a0, a1, a2 = arms[i_end, 0], arms[i_end, 1], arms[i_end, 2]
            oi = 6 * bi
            for sj in range(2):
                bj = end_body[e if sj == 0 else E + e]
                if bj >= nb:
                    continue
                oj = 6 * bj
                for c in range(6):
                    g0, g1, g2 = G[sj, 0, c], G[sj, 1, c], G[sj, 2, c]
                    H[oi, oj + c] += sgi * g0
                    H[oi + 1, oj + c] += sgi * g1
                    H[oi + 2, oj + c] += sgi * g2
                    H[oi + 3, oj + c] += sgi * (a1 * g2 - a2 * g1)
                    H[oi + 4, oj + c] += sgi * (a2 * g0 - a0 * g2)
                    H[oi + 5, oj + c] += sgi * (a0 * g1 - a1 * g0)
    for b in range(nb):
        tr = M[b, 0, 0] + M[b, 1, 1] + M[b, 2, 2]
        o = 6 * b + 3
        for i in range(3):
            for j in range(3):
                H[o + i, o + j] += 0.5 * (M[b, i, j] + M[b, j, i])
            H[o + i, o + i] -= tr
    C = fc.shape[0]
    for c in range(C):
        f = fc[c]
        if not f > 0.0:
            continue
        for i in range(n):
            ri = rows[c, i]
            if ri != 0.0:
                for j in range(n):
                    H[i, j] += kc * ri * rows[c, j]
        ia = cpb[c]
        ib = cqb[c]
        w = -f
        n0, n1, n2 = normal[c, 0], normal[c, 1], normal[c, 2]
        na = n0 * lever[c, 0] + n1 * lever[c, 1] + n2 * lever[c, 2]
        ny = n0 * y[c, 0] + n1 * y[c, 1] + n2 * y[c, 2]
        if cyl[c] != 0.0:
            w = _cylinder_curvature(H, c, ia, ib, nb, f, cyl[c], coff[c], normal, lever, y,
                                    rows)
        if ia < nb:
            o = 6 * ia + 3
            for i in range(3):
                for j in range(3):
                    h = 0.5 * (normal[c, i] * lever[c, j] + normal[c, j] * lever[c, i])
                    if i == j:
                        h -= na
                    H[o + i, o + j] += w * h
        if ib < nb:
            o = 6 * ib + 3
            for i in range(3):
                for j in range(3):
                    h = 0.5 * (y[c, i] * normal[c, j] + y[c, j] * normal[c, i])
                    if i == j:
                        h -= ny
                    H[o + i, o + j] += w * h
            # [n]× at (B rot, A trans), −[n]× at (B rot, B trans), and the transposes.
            nx = np.zeros((3, 3))
            nx[0, 1] = -n2
            nx[0, 2] = n1
            nx[1, 0] = n2
            nx[1, 2] = -n0
            nx[2, 0] = -n1
            nx[2, 1] = n0
            for i in range(3):
                for j in range(3):
                    if ia < nb:
                        H[o + i, 6 * ia + j] += w * nx[i, j]
                        H[6 * ia + j, o + i] += w * nx[i, j]
                    H[o + i, 6 * ib + j] -= w * nx[i, j]
                    H[6 * ib + j, o + i] -= w * nx[i, j]
            if ia < nb:
                oa = 6 * ia + 3
                for i in range(3):
                    for j in range(3):
                        h = -lever[c, i] * normal[c, j]
                        if i == j:
                            h += na
                        H[o + i, oa + j] += w * h
                        H[oa + j, o + i] += w * h
    return H


@njit(cache=True, error_model="numpy")
def _cylinder_curvature(H, c, ia, ib, nb, f, sg, radius, normal, lever, y, rows):
    """Add ``−f ∇²g`` of point-on-cylinder contact ``c`` to ``H`` but for its ``∇²p``
    part (contact.py's docstring) and return that part's coefficient ``f σ p/ρ``, with
    which the plane's curvature blocks of ``p = n·y`` are added by the caller."""
    n = H.shape[0]
    y0, y1, y2 = y[c, 0], y[c, 1], y[c, 2]
    a0, a1, a2 = lever[c, 0], lever[c, 1], lever[c, 2]
    n0, n1, n2 = normal[c, 0], normal[c, 1], normal[c, 2]
    pp = n0 * y0 + n1 * y1 + n2 * y2
    rho = math.sqrt(max(y0 * y0 + y1 * y1 + y2 * y2 - pp * pp, 1e-24))
    m = -f * sg / (2.0 * rho)
    # ∂p/∂q (the plane rows) and J_y (3 × n): I, −[a]× at A; −I at B.
    prow = np.zeros(n)
    Jy = np.zeros((3, n))
    if ia < nb:
        o = 6 * ia
        prow[o + 0], prow[o + 1], prow[o + 2] = n0, n1, n2
        prow[o + 3] = a1 * n2 - a2 * n1
        prow[o + 4] = a2 * n0 - a0 * n2
        prow[o + 5] = a0 * n1 - a1 * n0
        for i in range(3):
            Jy[i, o + i] = 1.0
        Jy[0, o + 4], Jy[0, o + 5] = a2, -a1
        Jy[1, o + 3], Jy[1, o + 5] = -a2, a0
        Jy[2, o + 3], Jy[2, o + 4] = a1, -a0
    if ib < nb:
        o = 6 * ib
        prow[o + 0], prow[o + 1], prow[o + 2] = -n0, -n1, -n2
        prow[o + 3] = n1 * y2 - n2 * y1
        prow[o + 4] = n2 * y0 - n0 * y2
        prow[o + 5] = n0 * y1 - n1 * y0
        for i in range(3):
            Jy[i, o + i] = -1.0
    cg = f * sg / rho
    for i in range(n):
        gi, pi = rows[c, i], prow[i]
        j0, j1, j2 = Jy[0, i], Jy[1, i], Jy[2, i]
        for j in range(n):
            H[i, j] += (cg * gi * rows[c, j] - 2.0 * m * pi * prow[j]
                        + 2.0 * m * (j0 * Jy[0, j] + j1 * Jy[1, j] + j2 * Jy[2, j]))
    if ia < nb:
        o = 6 * ia + 3
        ya = y0 * a0 + y1 * a1 + y2 * a2
        for i in range(3):
            for j in range(3):
                h = 0.5 * (y[c, i] * lever[c, j] + lever[c, i] * y[c, j])
                if i == j:
                    h -= ya
                H[o + i, o + j] += 2.0 * m * h
    return f * sg * pp / rho


# -- the Newton iteration (solver.py) -------------------------------------------


@njit(cache=True, error_model="numpy")
def _residuals(g):
    nb = g.shape[0] // 6
    rf = 0.0
    rm = 0.0
    for b in range(nb):
        for j in range(3):
            rf = max(rf, abs(g[6 * b + j]))
            rm = max(rm, abs(g[6 * b + 3 + j]))
    # max() drops NaN; keep the reference's "non-finite residual" visible.
    for i in range(g.shape[0]):
        if not math.isfinite(g[i]):
            return math.nan, math.nan
    return rf, rm


@njit(cache=True, error_model="numpy")
def _cap(step):
    nb = step.shape[0] // 6
    sq_t = 0.0
    sq_r = 0.0
    for b in range(nb):
        st = 0.0
        sr = 0.0
        for j in range(3):
            st += step[6 * b + j] ** 2
            sr += step[6 * b + 3 + j] ** 2
        sq_t = max(sq_t, st)
        sq_r = max(sq_r, sr)
    ratio = max(sq_t / _MT**2, sq_r / _MR**2)
    if ratio > 1.0:
        return _scaled(step, 1.0 / math.sqrt(ratio))
    return step


@njit(cache=True, error_model="numpy")
def _apply(r, R, step):
    nb = r.shape[0]
    r_new = np.empty_like(r)
    R_new = np.empty_like(R)
    Q = np.empty((3, 3))
    for b in range(nb):
        for j in range(3):
            r_new[b, j] = r[b, j] + step[6 * b + j]
        x, yy, z = step[6 * b + 3], step[6 * b + 4], step[6 * b + 5]
        t2 = x * x + yy * yy + z * z
        if t2 < 1e-8:
            a = 1.0 - t2 / 6.0 * (1.0 - t2 / 20.0)
            bb = 0.5 - t2 / 24.0 * (1.0 - t2 / 30.0)
        else:
            t = math.sqrt(t2)
            a = math.sin(t) / t
            bb = (1.0 - math.cos(t)) / t2
        Q[0, 0] = 1.0 - bb * (yy * yy + z * z)
        Q[0, 1] = -a * z + bb * x * yy
        Q[0, 2] = a * yy + bb * x * z
        Q[1, 0] = a * z + bb * x * yy
        Q[1, 1] = 1.0 - bb * (x * x + z * z)
        Q[1, 2] = -a * x + bb * yy * z
        Q[2, 0] = -a * yy + bb * x * z
        Q[2, 1] = a * x + bb * yy * z
        Q[2, 2] = 1.0 - bb * (x * x + yy * yy)
        for i in range(3):
            for j in range(3):
                R_new[b, i, j] = Q[i, 0] * R[b, 0, j] + Q[i, 1] * R[b, 1, j] + Q[i, 2] * R[b, 2, j]
    return r_new, R_new


@njit(cache=True, error_model="numpy")
def _residual_jacobian(H, g, torque, palm):
    if torque[0] == 0.0 and torque[1] == 0.0 and torque[2] == 0.0:
        return H
    J = H.copy()
    nb = g.shape[0] // 6
    for b in range(nb):
        x = 0.5 * g[6 * b + 3]
        yy = 0.5 * g[6 * b + 4]
        z = 0.5 * g[6 * b + 5]
        if b == palm:
            x += 0.5 * torque[0]
            yy += 0.5 * torque[1]
            z += 0.5 * torque[2]
        o = 6 * b + 3
        J[o + 0, o + 1] += z
        J[o + 0, o + 2] -= yy
        J[o + 1, o + 0] -= z
        J[o + 1, o + 2] += x
        J[o + 2, o + 0] += yy
        J[o + 2, o + 1] -= x
    return J


@njit(cache=True, error_model="numpy")
def _all_finite(x):
    ok = True
    for i in range(x.shape[0]):
        ok = ok and math.isfinite(x[i])
    return ok


@njit(cache=True, error_model="numpy")
def _cholesky_solve(A, b):
    """Solve ``A x = b`` for symmetric ``A`` by Cholesky (half the work of LU);
    ``ok`` False when ``A`` is not positive definite."""
    n = A.shape[0]
    Lc = np.empty((n, n))
    for j in range(n):
        d = A[j, j]
        for k in range(j):
            d -= Lc[j, k] * Lc[j, k]
        if not d > 0.0:
            return b, False
        d = math.sqrt(d)
        Lc[j, j] = d
        for i in range(j + 1, n):
            v = A[i, j]
            for k in range(j):
                v -= Lc[i, k] * Lc[j, k]
            Lc[i, j] = v / d
    x = np.empty(n)
    for i in range(n):
        v = b[i]
        for k in range(i):
            v -= Lc[i, k] * x[k]
        x[i] = v / Lc[i, i]
    for i in range(n - 1, -1, -1):
        v = x[i]
        for k in range(i + 1, n):
            v -= Lc[k, i] * x[k]
        x[i] = v / Lc[i, i]
    return x, True


@njit(cache=True, error_model="numpy")
def _newton_step(J, H, g, symmetric):
    """``p = −J⁻¹ g``, regularised ``(H + μD) p = −g`` when not a descent direction.
    Returns ``(p, ok)``; ok False only for a Hessian that no μ makes definite.

    ``symmetric``: ``J`` is ``H`` (no external torque).  A positive definite ``H``
    (the usual case near a stable equilibrium) is then solved by Cholesky, which
    also proves the step a descent direction; otherwise LU as the reference's
    ``np.linalg.solve``."""
    n = g.shape[0]
    if symmetric:
        p, ok = _cholesky_solve(J, _scaled(g, -1.0))
        if ok and _all_finite(p):
            return p, True
    p, ok = _lu_solve(J, _scaled(g, -1.0))
    if ok and _dot(g, p) < 0.0 and _all_finite(p):
        return p, True
    D = np.empty(n)
    for i in range(n):
        d = abs(H[i, i])
        D[i] = d if d > 0.0 else 1.0
    mu = 1e-8
    A = np.empty((n, n))
    for _ in range(30):
        for i in range(n):
            for j in range(n):
                A[i, j] = H[i, j]
            A[i, i] += mu * D[i]
        _x, definite = _cholesky_solve(A, g)  # the factorisation succeeds
        if not definite:
            mu *= 10.0
            continue
        q, ok = _lu_solve(A, _scaled(g, -1.0))
        return q, True
    return p, False


@njit(cache=True, error_model="numpy")
def _activation_step(arrays, kc, evb, J, step):
    """solver._activation_step: slack elements (and open contacts) that the step makes
    taut enter the Newton model, taut ones it makes clearly slack leave it.

    The constraint rows are the element length rows (dL/dx) and the
    negated contact rows of ``ev``; they are read in place (no stacked copy) and the
    modified system is assembled only in a round that changes the active set."""
    stiffness, compressive = arrays[2], arrays[3]
    n = J.shape[0]
    E = stiffness.shape[0]
    C = arrays[10].shape[0]
    (g, _e, arms, _L, stretch_e, _T, u, k_act, _M, gap, _n, _l, _y, crow,
     _fc) = _ev_views(evb, n // 6, E, C)
    m = E + C
    any_open = False
    for e in range(E):
        if not compressive[e] and not stretch_e[e] > 0.0:
            any_open = True
            break
    if not any_open:
        for c in range(C):
            if not -gap[c] > 0.0:
                any_open = True
                break
    if not any_open:
        return step
    # A tendon at its tension cap (taut, no axial stiffness) is left out of the
    # piecewise model, as in the reference (a capped tendon is never open above).
    free_e = np.empty(E, dtype=np.bool_)
    for e in range(E):
        free_e[e] = not compressive[e] and not (stretch_e[e] > 0.0 and k_act[e] == 0.0)
    # The element length rows dL/dx.
    end_body = arrays[0]
    nb = n // 6
    lrows = np.zeros((E, 6 * nb))
    for e in range(E):
        for side in range(2):
            i = e if side == 0 else E + e
            b = end_body[i]
            if b >= nb:
                continue
            s = -1.0 if side == 0 else 1.0
            u0, u1, u2 = u[e, 0], u[e, 1], u[e, 2]
            a0, a1, a2 = arms[i, 0], arms[i, 1], arms[i, 2]
            lrows[e, 6 * b + 0] += s * u0
            lrows[e, 6 * b + 1] += s * u1
            lrows[e, 6 * b + 2] += s * u2
            lrows[e, 6 * b + 3] += s * (a1 * u2 - a2 * u1)
            lrows[e, 6 * b + 4] += s * (a2 * u0 - a0 * u2)
            lrows[e, 6 * b + 5] += s * (a0 * u1 - a1 * u0)
    p = step
    pv = np.empty(m)
    predicted = np.empty(m, dtype=np.bool_)
    for _ in range(_MAX_ACTIVATION_ROUNDS):
        _constraint_values(lrows, crow, stretch_e, gap, p, pv)
        any_change = False
        for i in range(m):
            free = i >= E or free_e[i]
            s_i = stretch_e[i] if i < E else -gap[i - E]
            predicted[i] = pv[i] > 0.0 and free
            taut = s_i > 0.0 and free
            if (predicted[i] and not taut) or (taut and not predicted[i] and pv[i] < -s_i):
                any_change = True
        if not any_change:
            break
        A = J.copy()
        rhs = _scaled(g, -1.0)
        for i in range(m):
            free = i >= E or free_e[i]
            s_i = stretch_e[i] if i < E else -gap[i - E]
            taut = s_i > 0.0 and free
            on = predicted[i] and not taut
            off = taut and not predicted[i] and pv[i] < -s_i
            if not (on or off):
                continue
            k_i = stiffness[i] if i < E else kc
            k = k_i if on else -k_i
            sg = 1.0 if i < E else -1.0  # contact rows enter negated
            for a in range(n):
                row_a = sg * (lrows[i, a] if i < E else crow[i - E, a])
                ba = k * row_a
                if ba != 0.0:
                    for c in range(n):
                        row_c = sg * (lrows[i, c] if i < E else crow[i - E, c])
                        A[a, c] += ba * row_c
                rhs[a] -= k * s_i * row_a
        q, ok = _lu_solve(A, rhs)
        if not ok:
            break
        if not (_all_finite(q) and _dot(g, q) < 0.0):
            break
        qv = np.empty(m)
        _constraint_values(lrows, crow, stretch_e, gap, q, qv)
        same = True
        for i in range(m):
            free = i >= E or free_e[i]
            if predicted[i] != (qv[i] > 0.0 and free):
                same = False
                break
        p = q
        if same:
            break
    return p


@njit(cache=True, error_model="numpy")
def _constraint_values(lrows, crow, stretch_e, gap, p, out):
    """Linearised stretch after step ``p`` of every element then every contact, in
    ``out``: ``stretch + rows·p`` (contacts: ``−gap − crow·p``)."""
    E = lrows.shape[0]
    n = p.shape[0]
    for e in range(E):
        s = stretch_e[e]
        for j in range(n):
            s += lrows[e, j] * p[j]
        out[e] = s
    for c in range(crow.shape[0]):
        s = -gap[c]
        for j in range(n):
            s -= crow[c, j] * p[j]
        out[E + c] = s


@njit(cache=True, error_model="numpy")
def _palm_torque_work(torque, d, palm):
    o = 6 * palm + 3
    return torque[0] * d[o] + torque[1] * d[o + 1] + torque[2] * d[o + 2]


@njit(cache=True, error_model="numpy")
def _norm(x):
    return math.sqrt(_dot(x, x))


@njit(cache=True, error_model="numpy")
def solve(mf, mi, palm, kc, rest, gravity, force, torque, start, use_hint, tol_f, tol_m,
          max_iter, escape_saddles, want_hessian):
    """solver.solve_equilibrium as one compiled call.

    ``mf``, ``mi``: the model (:func:`pack`).  ``start``: the start state and hint flat,
    ``r (nb, 3), R (nb, 3, 3), hint (n, n)`` (:func:`start_buffer`, or the buffer of a
    previous result, which begins with the same three fields); the hint is used only
    with ``use_hint``.  Few arguments on purpose: numba unboxes every array argument of
    a call from Python (~0.15 µs each), and the model alone is 11 arrays.

    Returns ``(status, iterations, escapes, res_f, res_m, energy, has_H_final,
    has_H_last, buf)``: ``buf`` holds the final state, ``H_last`` (the Hessian of the
    last Newton step: the warm-start hint of the next solve; the given hint when no
    step was taken), the final evaluation (:func:`_evaluate`'s arrays) and its Hessian
    ``H_final``, flat in the order of :func:`layout`.  ``H_final`` is there on success
    with ``want_hessian`` or when the saddle check computed it anyway; otherwise
    :func:`final_hessian` fills it in later from the buffer (a pose-only caller, the
    simulated plant's tick, does not pay for it).
    """
    arrays = _unpack(mf, mi)
    nb = arrays[4].shape[0]
    n = 6 * nb
    r = start[:3 * nb].copy().reshape((nb, 3))
    R = start[3 * nb:12 * nb].copy().reshape((nb, 3, 3))
    hint = start[12 * nb:12 * nb + n * n].copy().reshape((n, n))
    E = arrays[2].shape[0]
    size_ev = _ev_size(nb, E, arrays[10].shape[0])
    # The current evaluation and a trial one (line search, saddle escape), swapped
    # when a trial point is accepted; the gradient is each buffer's first field.
    ev = np.empty(size_ev)
    ev_t = np.empty(size_ev)
    energy = _evaluate(arrays, palm, kc, r, R, rest, gravity, force, torque, ev)
    H = hint
    has_H = use_hint
    H_ev = np.zeros((n, n))
    has_H_ev = False
    escapes = 0
    res_f = 0.0
    res_m = 0.0
    status = STATUS_NO_CONVERGENCE
    iterations = max_iter
    for iteration in range(max_iter + 1):
        iterations = iteration
        res_f, res_m = _residuals(ev[:n])
        if not (math.isfinite(res_f) and math.isfinite(res_m)):
            status = STATUS_NON_FINITE
            break
        if res_f <= tol_f and res_m <= tol_m:
            if not escape_saddles:
                status = STATUS_OK
                break
            if not has_H_ev:
                H_ev = _hessian(arrays, kc, ev)
                has_H_ev = True
            # A clearly negative smallest eigenvalue, and its unit eigenvector (the
            # Cholesky factorisation proves the usual positive definite case cheaply).
            _x, definite = _cholesky_solve(H_ev, ev[:n])
            found = False
            vec = _x
            if not definite:
                lo, hi, vec = _symmetric_eigen(H_ev)
                found = lo < -1e-9 * max(abs(hi), 1.0)
            if not found:
                status = STATUS_OK
                break
            if escapes >= _MAX_SADDLE_ESCAPES or iteration >= max_iter:
                status = STATUS_SADDLE
                break
            # solver._escape_saddle along ±vec, from the step cap down.
            v = _cap(_scaled(vec, 1e6))
            noise = 64.0 * _EPS * (abs(energy) + 1e-3)
            escaped = False
            for _ in range(30):
                best = 0.0
                have_best = False
                best_r = r
                best_R = R
                for sgn in (1.0, -1.0):
                    d = _scaled(v, sgn)
                    r_t, R_t = _apply(r, R, d)
                    e_t = _evaluate(arrays, palm, kc, r_t, R_t, rest, gravity, force, torque,
                                    ev_t)
                    change = e_t - _palm_torque_work(torque, d, palm) - energy
                    if change < -noise and (not have_best or change < best):
                        best = change
                        have_best = True
                        best_r = r_t
                        best_R = R_t
                if have_best:
                    r = best_r
                    R = best_R
                    energy = _evaluate(arrays, palm, kc, r, R, rest, gravity, force,
                                       torque, ev)
                    has_H_ev = False
                    escaped = True
                    break
                v = _scaled(v, 0.5)
            if not escaped:
                status = STATUS_OK
                break
            escapes += 1
            continue
        if iteration == max_iter:
            break  # STATUS_NO_CONVERGENCE
        if iteration > 0 or not use_hint:
            if not has_H_ev:
                H_ev = _hessian(arrays, kc, ev)
                has_H_ev = True
            H = H_ev
        has_H = True
        g = ev[:n]  # a view: ev is only swapped after its last use below
        J = _residual_jacobian(H, g, torque, palm)
        unloaded = torque[0] == 0.0 and torque[1] == 0.0 and torque[2] == 0.0
        step, ok = _newton_step(J, H, g, unloaded)
        if not ok:
            status = STATUS_REGULARISATION
            break
        step = _activation_step(arrays, kc, ev, J, step)
        step = _cap(step)
        slope = _dot(g, step)
        noise = 64.0 * _EPS * (abs(energy) + 1e-3)
        alpha = 1.0
        accepted = False
        r_t = r
        R_t = R
        e_t = energy
        for _ in range(_MAX_BACKTRACKS):
            d = _scaled(step, alpha)
            r_t, R_t = _apply(r, R, d)
            torque_work = alpha * _palm_torque_work(torque, step, palm)
            full = alpha == 1.0
            e_t = _evaluate(arrays, palm, kc, r_t, R_t, rest, gravity, force, torque, ev_t)
            decrease = e_t - torque_work - energy
            if decrease <= _ARMIJO * alpha * slope + noise:
                accepted = True
                break
            if full and abs(decrease) <= 1e3 * noise and _norm(ev_t[:n]) < _norm(g):
                accepted = True
                break
            alpha *= 0.5
        if not accepted:
            status = STATUS_LINE_SEARCH
            break
        r = r_t
        R = R_t
        ev, ev_t = ev_t, ev
        energy = e_t
        has_H_ev = False
    if status == STATUS_OK and want_hessian and not has_H_ev:
        H_ev = _hessian(arrays, kc, ev)
        has_H_ev = True
    # The result in one buffer (boxing one array for Python costs about as much as
    # boxing a scalar; the 19 separate arrays cost ~8 µs a call), in layout() order.
    size = r.size + R.size + H.size + size_ev + H_ev.size
    buf = np.empty(size)
    # Every array flat (a reshaped view: numba's ravel copies): one _put
    # specialisation instead of one per dimension (compile time).
    o = _put(buf, np.int64(0), r.reshape(r.size))  # not a literal: one _put signature
    o = _put(buf, o, R.reshape(R.size))
    o = _put(buf, o, H.reshape(H.size))
    o = _put(buf, o, ev)
    o = _put(buf, o, H_ev.reshape(H_ev.size))
    return status, iterations, escapes, res_f, res_m, energy, has_H_ev, has_H, buf


@njit(cache=True, error_model="numpy")
def solve_batch(mf, mi, palm, kc, rest, gravity, force, torque, starts, use_hint, tol_f,
                tol_m, max_iter, escape_saddles):
    """:func:`solve` for many inputs of one model in one call (the calibration fit's
    dwells): row ``i`` of ``rest`` (N, E), ``starts`` (N, S) and ``use_hint`` (N,)
    with the shared ``gravity``, ``force`` and ``torque``.

    Returns ``(status (N,), iterations (N,), has_hint (N,), bufs (N, size))``: row
    ``i`` of ``bufs`` is :func:`solve`'s buffer for input ``i`` (undefined where
    ``status[i] != 0``), so ``bufs`` is the ``starts`` of a warm-started next batch,
    with ``has_hint`` its ``use_hint``.
    """
    N = rest.shape[0]
    status = np.empty(N, dtype=np.int64)
    iterations = np.empty(N, dtype=np.int64)
    has_hint = np.empty(N, dtype=np.bool_)
    out = np.empty((0, 0))
    for i in range(N):
        res = solve(mf, mi, palm, kc, rest[i], gravity, force, torque, starts[i],
                    use_hint[i], tol_f, tol_m, max_iter, escape_saddles, True)
        status[i] = res[0]
        iterations[i] = res[1]
        has_hint[i] = res[7]
        buf = res[8]
        if i == 0:
            out = np.empty((N, buf.shape[0]))
        for j in range(buf.shape[0]):
            out[i, j] = buf[j]
    return status, iterations, has_hint, out


def layout(nb, E, C):
    """Offsets of the fields in :func:`solve`'s flat result buffer: a dict ``name →
    (start, shape)`` in the order :func:`solve` writes them (plain Python, used
    by the front end to make views)."""
    n = 6 * nb
    fields = (("positions", (nb, 3)), ("rotations", (nb, 3, 3)), ("last_hessian", (n, n)),
              ("gradient", (n,)), ("ends", (2 * E, 3)), ("arms", (2 * E, 3)),
              ("lengths", (E,)), ("stretch", (E,)), ("tensions", (E,)),
              ("directions", (E, 3)), ("active_stiffness", (E,)), ("M", (nb, 3, 3)),
              ("gap", (C,)), ("normal", (C, 3)), ("lever", (C, 3)), ("y", (C, 3)),
              ("rows", (C, n)), ("contact_forces", (C,)), ("hessian", (n, n)))
    out = {}
    start = 0
    for name, shape in fields:
        size = 1
        for d in shape:
            size *= d
        out[name] = (start, shape)
        start += size
    out["_size"] = (start, ())
    return out


@njit(cache=True, error_model="numpy")
def _put(buf, o, a):
    """Copy the 1-D array ``a`` into ``buf[o:]``; returns the next offset.

    Through a view indexed by the loop counter: ``buf[o + i]`` may be negative as far
    as LLVM can tell, so it kept numba's wraparound check per element and did not
    vectorise (4 µs instead of 0.5 µs for a contact model's result)."""
    out = buf[o:o + a.shape[0]]
    for i in range(a.shape[0]):
        out[i] = a[i]
    return o + a.shape[0]


@njit(cache=True, error_model="numpy")
def _unpack(mf, mi):
    """The model arrays (module docstring order) as views of :func:`pack`'s two
    buffers (plus the boolean ``compressive``)."""
    E = mi[0]
    nb = mi[1]
    C = mi[2]
    o = 3
    end_body = mi[o:o + 2 * E]
    o += 2 * E
    compressive = mi[o:o + E] != 0
    o += E
    cpb = mi[o:o + C]
    o += C
    cqb = mi[o:o + C]
    f = 0
    end_local = mf[f:f + 6 * E].reshape((2 * E, 3))
    f += 6 * E
    stiffness = mf[f:f + E]
    f += E
    mass = mf[f:f + nb]
    f += nb
    com_local = mf[f:f + 3 * nb].reshape((nb, 3))
    f += 3 * nb
    cpl = mf[f:f + 3 * C].reshape((C, 3))
    f += 3 * C
    cnl = mf[f:f + 3 * C].reshape((C, 3))
    f += 3 * C
    coff = mf[f:f + C]
    f += C
    max_tension = mf[f:f + E]
    f += E
    cyl = mf[f:f + C]
    return (end_body, end_local, stiffness, compressive, mass, com_local, cpb, cqb, cpl,
            cnl, coff, max_tension, cyl)


# -- entry points for derived quantities and checks ------------------------------


@njit(cache=True, error_model="numpy")
def evaluate_with_hessian(arrays, palm, kc, r, R, rest, gravity, force, torque):
    """Energy, gradient and Hessian at one state: ``(energy, gradient, hessian)``."""
    nb = r.shape[0]
    ev = np.empty(_ev_size(nb, arrays[2].shape[0], arrays[10].shape[0]))
    energy = _evaluate(arrays, palm, kc, r, R, rest, gravity, force, torque, ev)
    return energy, ev[:6 * nb].copy(), _hessian(arrays, kc, ev)


@njit(cache=True, error_model="numpy")
def final_hessian(mf, mi, kc, buf):
    """Write the Hessian of the evaluation held in a :func:`solve` result buffer into
    the buffer's last field (``hessian``, :func:`layout`): the same
    :func:`_hessian` of the same arrays as :func:`solve` would have computed, so the
    same numbers."""
    arrays = _unpack(mf, mi)
    E = mi[0]
    nb = mi[1]
    C = mi[2]
    n = 6 * nb
    o = 12 * nb + n * n  # positions, rotations, last_hessian
    size_ev = _ev_size(nb, E, C)
    H = _hessian(arrays, kc, buf[o:o + size_ev])
    _put(buf, o + size_ev, H.reshape(H.size))


@njit(cache=True, error_model="numpy")
def condensed_stiffness(H, palm):
    """Schur complement of the palm block of ``H``, symmetrised, shape (6, 6)."""
    n = H.shape[0]
    m = n - 6
    p0 = 6 * palm
    Hpp = H[p0:p0 + 6, p0:p0 + 6].copy()
    if m == 0:
        return Hpp
    other = np.empty(m, dtype=np.int64)
    k = 0
    for i in range(n):
        if i < p0 or i >= p0 + 6:
            other[k] = i
            k += 1
    Hoo = np.empty((m, m))
    Hpo = np.empty((6, m))
    for i in range(m):
        for j in range(m):
            Hoo[i, j] = H[other[i], other[j]]
    for i in range(6):
        for j in range(m):
            Hpo[i, j] = H[p0 + i, other[j]]
    K = Hpp.copy()
    for c in range(6):
        x, _ok = _lu_solve(Hoo, Hpo[c].copy())
        for i in range(6):
            K[i, c] -= _dot(Hpo[i], x)
    out = np.empty((6, 6))
    for i in range(6):
        for j in range(6):
            out[i, j] = 0.5 * (K[i, j] + K[j, i])
    return out


def pack(geom) -> tuple[np.ndarray, np.ndarray]:
    """The arrays of a :class:`~wristctl.statics.energy.Geometry` as the kernel's two
    model buffers ``(mf float64, mi int64)``; :func:`_unpack` reads them."""
    cs = geom.contacts
    E, nb, C = int(geom.n_elements), int(geom.n_free), int(cs.offset.shape[0])
    mi = np.concatenate((
        np.array([E, nb, C], dtype=np.int64),
        np.asarray(geom.end_body, dtype=np.int64).ravel(),
        np.asarray(geom.compressive, dtype=np.int64).ravel(),
        np.asarray(cs.point_body, dtype=np.int64).ravel(),
        np.asarray(cs.plane_body, dtype=np.int64).ravel(),
    ))
    mf = np.concatenate((
        np.asarray(geom.end_local, dtype=float).ravel(),
        np.asarray(geom.stiffness, dtype=float).ravel(),
        np.asarray(geom.mass, dtype=float).ravel(),
        np.asarray(geom.com_local, dtype=float).ravel(),
        np.asarray(cs.point_local, dtype=float).ravel(),
        np.asarray(cs.normal_local, dtype=float).ravel(),
        np.asarray(cs.offset, dtype=float).ravel(),
        np.asarray(geom.max_tension, dtype=float).ravel(),
        np.zeros(C) if cs.cylinder is None else np.asarray(cs.cylinder, dtype=float),
    ))
    return np.ascontiguousarray(mf), np.ascontiguousarray(mi)


def arrays_of(packed: tuple[np.ndarray, np.ndarray]) -> tuple:
    """The model arrays tuple of :func:`_evaluate` and friends, from :func:`pack`."""
    return _unpack(*packed)


def start_buffer(positions: np.ndarray, rotations: np.ndarray,
                 hint: np.ndarray | None) -> np.ndarray:
    """:func:`solve`'s ``start`` from a state and an optional Hessian hint."""
    nb = positions.shape[0]
    h = np.zeros(36 * nb * nb) if hint is None else np.asarray(hint, dtype=float).ravel()
    return np.concatenate((np.asarray(positions, dtype=float).ravel(),
                           np.asarray(rotations, dtype=float).ravel(), h))
