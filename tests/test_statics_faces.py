"""Finite plate faces (``contact.face_band_m``, off by default).

Properties: the face weight is 1 inside ``R − b``, 0 outside ``R``, monotone and C¹
across both band edges; the weighted contact energy has its exact gradient and Hessian
(finite differences, symmetric) with a point inside the band; a point just outside the
opposing face carries no force (issue 27: 6.88 N on infinite planes); a model whose
contacts all lie well inside the faces solves to the same equilibrium as infinite
planes.  Without ``face_band_m`` nothing changes (and the compiled kernel solves).
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from wristctl.config import Where
from wristctl.config.wrist import parse_wrist_config
from wristctl.errors import ConfigError
from wristctl.statics import WristModel
from wristctl.statics.contact import ContactKinematics, face_weights
from wristctl.statics.energy import evaluate
from wristctl.statics.rotations import matrix_from_rotation_vector

MM = 1e-3
BAND = 0.2 * MM


def _faces(base: WristModel, band: float | None, **contact) -> WristModel:
    doc = copy.deepcopy(dict(base.config.raw))
    doc["contact"]["face_band_m"] = band
    doc["contact"].update(contact)
    return WristModel.from_wrist_config(parse_wrist_config(doc, Where("<test faces>")))


@pytest.fixture(scope="module")
def models() -> dict[str, WristModel]:
    plain = WristModel.from_config()
    return {"plain": plain, "faces": _faces(plain, BAND)}


@pytest.fixture(scope="module")
def single_limit(models):
    """The default model's single antagonistic limit: a palm rim point 3 µm outside the
    forearm's disk carries 6.88 N (issue 27)."""
    from wristctl.paper import antagonistic_limits

    return antagonistic_limits(models["plain"])[0]


def test_off_by_default_and_the_kernel_still_solves(models) -> None:
    plain = models["plain"]
    assert plain.config.contact.face_band_m is None
    assert plain.geometry.contacts.face_radius is None
    assert plain.kernel is not None
    assert _faces(plain, None).geometry.contacts.face_radius is None


@pytest.mark.parametrize(("band", "extra", "words"), [
    (-1e-4, {}, "> 0"), (0.0, {}, "> 0"), (0.02, {}, "0.0125"),
    (1e-4, {"section": "square"}, "round plates only"), ("x", {}, "expected a number")])
def test_a_bad_face_band_is_refused_naming_the_key(models, band, extra, words) -> None:
    with pytest.raises(ConfigError) as exc:
        _faces(models["plain"], band, **extra)
    assert "face_band_m" in str(exc.value) and words in str(exc.value)


def test_the_face_weight_is_one_inside_zero_outside_and_c1(models) -> None:
    cs = models["faces"].geometry.contacts
    R = float(cs.face_radius[0])
    rho = np.concatenate([np.linspace(R - 3 * BAND, R + BAND, 4001),
                          [R - BAND - 1e-12, R - BAND + 1e-12, R - 1e-12, R + 1e-12]])
    C = rho.size
    y = np.column_stack([rho, np.zeros(C), np.full(C, 0.01)])
    n = np.tile([0.0, 0.0, 1.0], (C, 1))
    ck = ContactKinematics(np.zeros(C), n, y.copy(), y, np.zeros((C, 12)))
    sub = type(cs)(cs.pair_names, np.zeros(C, dtype=np.intp), np.zeros(C, dtype=np.intp),
                   np.ones(C, dtype=np.intp), y, n, np.zeros(C), cs.stiffness,
                   np.full(C, R), BAND)
    w, w_s, w_ss = face_weights(sub, ck)
    inside, outside = rho <= R - BAND, rho >= R
    assert np.all(w[inside] == 1.0) and np.all(w[outside] == 0.0)
    order = np.argsort(rho)
    assert np.all(np.diff(w[order]) <= 0.0)  # monotone: less force farther out
    # C¹: the slope in ρ (2ρ ∂w/∂s) vanishes at both edges, and matches differences.
    slope = 2.0 * rho * w_s
    edges = np.abs(rho - (R - BAND)) < 1e-9
    edges |= np.abs(rho - R) < 1e-9
    assert np.abs(slope[edges]).max() <= 1e-6 / BAND
    r4 = rho[:4001]
    fd = np.gradient(w[:4001], r4)
    assert np.abs(fd - slope[:4001]).max() <= 1e-3 * 1.5 / BAND
    # ∂²w/∂s² against differences of ∂w/∂s.
    s = r4 ** 2
    fd2 = np.gradient(w_s[:4001], s)
    band_pts = (r4 > R - BAND + 2e-6) & (r4 < R - 2e-6)
    scale = np.abs(w_ss[:4001][band_pts]).max()
    assert np.abs(fd2[band_pts] - w_ss[:4001][band_pts]).max() <= 1e-2 * scale


def test_a_point_just_outside_the_opposing_face_carries_no_force(models, single_limit
                                                                 ) -> None:
    eq = single_limit
    geom = models["faces"].geometry
    zero3 = np.zeros(3)
    plain_ev = evaluate(models["plain"].geometry, eq.positions, eq.rotations,
                        eq.rest_length_all, eq.gravity, zero3, zero3)
    face_ev = evaluate(geom, eq.positions, eq.rotations, eq.rest_length_all, eq.gravity,
                       zero3, zero3)
    ck = face_ev.contact
    y, n = ck.offset_from_plane_body, ck.normal
    rho = np.sqrt(np.einsum("ci,ci->c", y, y) - np.einsum("ci,ci->c", n, y) ** 2)
    R = geom.contacts.face_radius
    pressed = np.flatnonzero(plain_ev.contact_forces > 0.0)
    out = pressed[rho[pressed] > R[pressed]]
    assert out.size >= 1, "the default limit has a pressed point outside the face"
    assert plain_ev.contact_forces[out].max() > 5.0  # 6.88 N on the infinite plane
    assert np.all(face_ev.contact_forces[out] == 0.0)
    deep = pressed[rho[pressed] < R[pressed] - BAND]
    np.testing.assert_allclose(face_ev.contact_forces[deep], plain_ev.contact_forces[deep],
                               rtol=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_the_weighted_contact_energy_has_its_exact_gradient_and_hessian(
        models, single_limit, seed) -> None:
    geom = models["faces"].geometry
    eq = single_limit
    rng = np.random.default_rng(seed)
    positions = eq.positions.copy()
    rotations = eq.rotations.copy()
    # Press the palm 10-30 µm on and shift it so that a pressed point is in the band.
    positions[geom.palm] += np.array([0.0, 0.0, -rng.uniform(10, 30)]) * 1e-6
    positions[geom.palm, :2] += rng.uniform(-0.05, 0.05, 2) * MM
    rest, g = eq.rest_length_all, eq.gravity
    zero3 = np.zeros(3)
    ev = evaluate(geom, positions, rotations, rest, g, zero3, zero3)
    w_s = face_weights(geom.contacts, ev.contact)[1]
    act = ev.contact_forces > 0.0
    assert np.any(act & (w_s != 0.0)), "a pressed point must lie in the band"

    def state(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q = q.reshape(2, 6)
        return positions + q[:, :3], matrix_from_rotation_vector(q[:, 3:]) @ rotations

    def V(q: np.ndarray) -> float:
        return evaluate(geom, *state(q), rest, g, zero3, zero3, gradient=False).energy

    def grad(q: np.ndarray) -> np.ndarray:
        return evaluate(geom, *state(q), rest, g, zero3, zero3).gradient

    basis = np.eye(12)
    h = 1e-8
    g_fd = np.array([(V(h * e) - V(-h * e)) / (2 * h) for e in basis])
    assert np.abs(g_fd - ev.gradient).max() <= 1e-6 * np.abs(ev.gradient).max()
    h2 = 1e-9
    H_fd = np.array([(grad(h2 * e) - grad(-h2 * e)) / (2 * h2) for e in basis]).T
    H = ev.hessian
    assert np.abs(H - H.T).max() <= 1e-12 * np.abs(H).max()
    assert np.abs(0.5 * (H_fd + H_fd.T) - H).max() <= 1e-6 * np.abs(H).max()


def test_contacts_well_inside_the_faces_solve_as_on_infinite_planes(models) -> None:
    # At 10 mm rest lengths the carpal's end rests on the forearm (issue 27: 0.18 N),
    # its outline 15 mm inside the face: the same equilibrium both ways.  (Palm-forearm
    # contacts of the two equal plates always lie at the rim, in the band.)
    rest = np.full(4, 10.0) * MM
    a = models["plain"].equilibrium(rest)
    b = models["faces"].equilibrium(rest)
    zero3 = np.zeros(3)
    ev = evaluate(models["faces"].geometry, b.positions, b.rotations, b.rest_length_all,
                  b.gravity, zero3, zero3)
    w = face_weights(models["faces"].geometry.contacts, ev.contact)[0]
    assert np.all(w[b.contact_forces > 0.0] == 1.0)
    assert np.abs(a.positions - b.positions).max() <= 1e-9
    assert a.active_contacts == b.active_contacts == ("carpal-forearm",)
    assert b.residual_force_N <= 1e-9 and b.residual_moment_Nm <= 1e-10
    assert math.isclose(a.radial_stiffness, b.radial_stiffness, rel_tol=1e-6)
