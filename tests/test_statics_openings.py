"""Through-openings in the plates (``contact.plates.<body>.opening_diameter_m``, 0 by default).

Properties: the default (0) keeps the pocket bottom; bad values are refused naming the
key; a plate with an opening has no far face for the carpal's end (a carpal pushed past
it carries no force there), and its wall is a point-on-cylinder contact whose energy has
its exact gradient and Hessian (finite differences), whose energy and force are
continuous as the carpal's side reaches the opening's edge, and which the compiled
kernel evaluates and solves like the numpy reference (poses to 1e-12 m); the force on a
wall point is radial; ``statics --json`` names the opening.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from wristctl.config import Where
from wristctl.config.wrist import parse_wrist_config
from wristctl.errors import ConfigError
from wristctl.statics import WristModel, backend, kernel
from wristctl.statics.contact import contact_energy
from wristctl.statics.energy import evaluate
from wristctl.statics.rotations import matrix_from_rotation_vector

MM = 1e-3
OPENING = 21 * MM  # 0.5 mm of clearance around the 20 mm carpal
# The round reading with a pocket (pinned for tests): the openings replace its bottom.
ROUND_POCKET = Path(__file__).parent / "data" / "round_pocket" / "wrist.yaml"


def _opened(base: WristModel, diameter, plates=("forearm", "palm"), **contact):
    doc = copy.deepcopy(dict(base.config.raw))
    for name in plates:
        doc["contact"]["plates"][name]["opening_diameter_m"] = diameter
    doc["contact"].update(contact)
    return parse_wrist_config(doc, Where("<test openings>"))


@pytest.fixture(scope="module")
def models() -> dict[str, WristModel]:
    plain = WristModel.from_config(ROUND_POCKET)
    cfg = _opened(plain, OPENING)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(backend.ENV_VAR, "numpy")
        ref = WristModel.from_wrist_config(cfg)
    return {"plain": plain, "open": WristModel.from_wrist_config(cfg), "open_np": ref}


def _carpal(m: WristModel) -> int:
    return m.geometry.free_bodies.index("carpal")


def test_zero_keeps_the_pocket_bottom_and_the_default_has_openings(models) -> None:
    default = WristModel.from_config()  # the corners reading: annular plates
    assert all(p.opening_diameter_m > 0.0 for p in default.config.contact.plates)
    assert default.geometry.contacts.cylinder is not None and default.kernel is not None
    plain = models["plain"]
    assert all(p.opening_diameter_m == 0.0 for p in plain.config.contact.plates)
    assert plain.geometry.contacts.cylinder is None
    assert plain.kernel is not None
    zero = WristModel.from_wrist_config(_opened(plain, 0.0))
    assert zero.geometry.contacts.size == plain.geometry.contacts.size
    assert zero.geometry.contacts.cylinder is None


@pytest.mark.parametrize(("value", "extra", "words"), [
    (-1e-3, {}, ">= 0"), (0.02, {}, "carpal's width"), (0.015, {}, "carpal's width"),
    (0.05, {}, "plate's width"), (0.021, {"section": "square"}, "round sections only"),
    ("x", {}, "expected a number")])
def test_a_bad_opening_is_refused_naming_the_key(models, value, extra, words) -> None:
    with pytest.raises(ConfigError) as exc:
        _opened(models["plain"], value, **extra)
    assert "opening_diameter_m" in str(exc.value) and words in str(exc.value)


def test_through_the_opening_there_is_no_bottom(models) -> None:
    # Put the carpal's lower end 1 mm past the forearm's far face.
    for name, bottom in (("plain", True), ("open_np", False)):
        m = models[name]
        eq = m.equilibrium()
        spec = m.config.contact
        pos = eq.positions.copy()
        pos[_carpal(m), 2] = spec.plates[0].outer_face_z_m + 0.5 * spec.carpal.height_m - MM
        ev = evaluate(m.geometry, pos, eq.rotations, eq.rest_length_all, eq.gravity,
                      np.zeros(3), np.zeros(3))
        cs = m.geometry.contacts
        on_forearm = ev.contact_forces[np.array(cs.pair_names)[cs.pair] == "carpal-forearm"]
        assert bool(on_forearm.max() > 1.0) is bottom


def _pressed(m: WristModel, rng: np.random.Generator):
    """A pose with the carpal shifted and tilted in its openings (wall contacts loaded)."""
    eq = m.equilibrium(rng.uniform(20, 36, 4) * MM)
    pos, rot = eq.positions.copy(), eq.rotations.copy()
    c = _carpal(m)
    pos[c, :2] += rng.uniform(0.3, 0.9) * MM * rng.choice([-1, 1], 2)
    rot[c] = matrix_from_rotation_vector(rng.uniform(-0.04, 0.04, 3)) @ rot[c]
    return eq, pos, rot


@pytest.mark.parametrize("seed", range(4))
def test_the_wall_energy_has_its_exact_gradient_and_hessian(models, seed) -> None:
    m = models["open_np"]
    geom = m.geometry
    eq, positions, rotations = _pressed(m, np.random.default_rng(seed))
    rest, g, z = eq.rest_length_all, eq.gravity, np.zeros(3)
    ev = evaluate(geom, positions, rotations, rest, g, z, z)
    cyl = geom.contacts.cylinder
    assert np.any((ev.contact_forces > 0) & (cyl > 0)) and np.any(
        (ev.contact_forces > 0) & (cyl < 0)), "both kinds of wall contact must be loaded"

    def state(q):
        q = q.reshape(2, 6)
        return positions + q[:, :3], matrix_from_rotation_vector(q[:, 3:]) @ rotations

    def V(q):
        return evaluate(geom, *state(q), rest, g, z, z, gradient=False).energy

    def grad(q):
        return evaluate(geom, *state(q), rest, g, z, z).gradient

    basis = np.eye(12)
    h = 1e-7
    g_fd = np.array([(V(h * e) - V(-h * e)) / (2 * h) for e in basis])
    assert np.linalg.norm(g_fd - ev.gradient) <= 1e-6 * np.linalg.norm(ev.gradient)
    H_fd = np.array([(grad(h * e) - grad(-h * e)) / (2 * h) for e in basis]).T
    H = ev.hessian
    assert np.abs(H - H.T).max() <= 1e-12 * np.abs(H).max()
    assert np.abs(0.5 * (H_fd + H_fd.T) - H).max() <= 1e-5 * np.abs(H).max()


def test_energy_and_force_are_continuous_at_the_opening_edge(models) -> None:
    # Slide the carpal sideways through the point where its side meets the forearm
    # opening's edge: the penalty ½ k_c g² and its force k_c g start from 0.
    m = models["open_np"]
    geom = m.geometry
    eq = m.equilibrium()
    c = _carpal(m)
    cs = geom.contacts
    z = np.zeros(3)

    def at(dx: float):
        pos = eq.positions.copy()
        pos[c, 0] += dx
        ev = evaluate(geom, pos, eq.rotations, eq.rest_length_all, eq.gravity, z, z)
        return contact_energy(cs, ev.contact.gap), ev.contact_forces

    # The first touching shift: the gaps are linear in a pure translation to first order;
    # bisect the shift at which the smallest wall gap closes.
    lo, hi = 0.0, 2 * MM
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if at(mid)[1].max() == 0.0 else (lo, mid)
    kc = cs.stiffness
    for d in (1e-9, 1e-8):
        e_in, f_in = at(lo - d)
        e_out, f_out = at(hi + d)
        assert f_in.max() == 0.0 and e_in == 0.0
        assert f_out.max() <= kc * 2.1 * d and e_out <= 0.5 * kc * (2.1 * d) ** 2 * cs.size


@pytest.mark.parametrize("seed", range(6))
def test_the_kernel_agrees_with_the_reference_with_openings(models, seed) -> None:
    km, nm = models["open"], models["open_np"]
    assert isinstance(km.kernel, backend.KernelSolver)
    rng = np.random.default_rng(40 + seed)
    rest = rng.uniform(0.0, 40.0, 4) * MM
    d = rng.normal(size=3)
    gravity = 9.81 * d / np.linalg.norm(d)
    wrench = (np.concatenate([rng.uniform(-2, 2, 3), rng.uniform(-0.02, 0.02, 3)])
              if seed % 2 else np.zeros(6))
    k, n = km.equilibrium(rest, gravity, wrench), nm.equilibrium(rest, gravity, wrench)
    for a, b in ((k, n), (km.equilibrium(rest + 0.05 * MM, gravity, wrench, start=k),
                          nm.equilibrium(rest + 0.05 * MM, gravity, wrench, start=n))):
        assert np.abs(a.positions - b.positions).max() <= 1e-12
        assert np.abs(a.rotations - b.rotations).max() <= 1e-10
        assert a.iterations == b.iterations and a.stable == b.stable
        assert a.active_contacts == b.active_contacts
        np.testing.assert_allclose(a.hessian, b.hessian, rtol=0,
                                   atol=1e-9 * np.abs(b.hessian).max())
    eq, positions, rotations = _pressed(nm, rng)
    z = np.zeros(3)
    ks = km.kernel
    energy, grad, H = kernel.evaluate_with_hessian(
        ks.arrays, ks.palm, ks.kc, positions, rotations, eq.rest_length_all, eq.gravity, z, z)
    ref = evaluate(nm.geometry, positions, rotations, eq.rest_length_all, eq.gravity, z, z)
    assert np.any(ref.contact_forces > 0.0)
    assert energy == pytest.approx(ref.energy, rel=1e-13, abs=1e-15)
    assert np.abs(grad - ref.gradient).max() <= 1e-12 * np.abs(ref.gradient).max()
    assert np.abs(H - ref.hessian).max() <= 1e-12 * np.abs(ref.hessian).max()


def test_the_wall_pushes_radially_and_the_json_names_the_opening(models) -> None:
    m = models["open"]
    eq = m.equilibrium([0.0, 30 * MM, 60 * MM, 30 * MM])  # the single limit drive
    doc = eq.to_json()
    plates = doc["contacts"]["shapes"]["plates"]
    assert [p["opening_diameter_m"] for p in plates] == [OPENING, OPENING]
    walls = [p for p in doc["contacts"]["points"] if p["pair"].startswith("carpal-")]
    assert walls, "the tilted palm presses the carpal against its openings"
    free = m.geometry.free_bodies
    axis = {"forearm": np.array([0.0, 0.0, 1.0])}
    for name in free:
        axis[name] = eq.rotations[free.index(name)] @ np.array([0.0, 0.0, 1.0])
    for p in walls:
        assert abs(np.dot(p["normal_world"], axis[p["plane_body"]])) <= 1e-12
        assert np.linalg.norm(p["normal_world"]) == pytest.approx(1.0, abs=1e-12)
    assert "opening_diameter_m" not in str(models["plain"].equilibrium().to_json())
