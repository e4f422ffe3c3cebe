"""Lagged, regularised Coulomb friction at the contacts (``contact.friction_coefficient``,
0 by default).

Properties, each on its own: μ = 0 is the frictionless model (and the compiled kernel
still solves it); a cold start carries no friction; the friction energy has its exact
gradient and Hessian (finite differences) on plane and cylinder contacts, sticking and
sliding; a tangential load below μN from a resting state sticks, moving the contact
point by the load over the friction spring μN/ε; one above μN slides far beyond ε with
every sliding contact at its Coulomb limit μλ; the same inputs from two warm starts
give two equilibria with friction and one without; bad values are refused naming the key.
"""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from wristctl.config import Where
from wristctl.config.wrist import parse_wrist_config
from wristctl.errors import ConfigError
from wristctl.statics import WristModel, backend
from wristctl.statics.energy import evaluate
from wristctl.statics.friction import friction_state
from wristctl.statics.rotations import matrix_from_rotation_vector

MM = 1e-3
MU = 1.0  # NTRT's (Bullet's) default
# A slip scale at which the friction spring μN/ε (≈ 1e6 N/m at the limit's 12 N) is
# three orders above the tendons' (≈ 1e3 N/m): a sticking palm load goes into friction.
SLIP = 1e-5
# The round reading with a pocket (pinned for tests): its single antagonistic limit
# rests the palm's rim on the forearm's face.
ROUND_POCKET = Path(__file__).parent / "data" / "round_pocket" / "wrist.yaml"


def _friction(base: WristModel, **contact) -> WristModel:
    doc = copy.deepcopy(dict(base.config.raw))
    doc["contact"].update(contact)
    return WristModel.from_wrist_config(parse_wrist_config(doc, Where("<test friction>")))


@pytest.fixture(scope="module")
def models() -> dict[str, WristModel]:
    plain = WristModel.from_config(ROUND_POCKET)
    return {"plain": plain,
            "friction": _friction(plain, friction_coefficient=MU, friction_slip_m=SLIP)}


@pytest.fixture(scope="module")
def limits():
    """The single antagonistic limit of each model (the palm resting on the forearm),
    driven there slowly (each step warm-started, so with friction along its history)."""
    from wristctl.paper import antagonistic_limits

    def of(model: WristModel):
        return antagonistic_limits(model)[0]

    return of


def test_zero_friction_is_the_frictionless_model(models) -> None:
    plain = models["plain"]
    assert plain.config.contact.friction_coefficient == 0.0
    zero = _friction(plain, friction_coefficient=0.0, friction_slip_m=2e-4)
    assert zero.kernel is not None and plain.kernel is not None
    rest = np.array([26.0, 30.0, 34.0, 30.0]) * MM
    a = plain.equilibrium(rest)
    b = zero.equilibrium(rest)
    assert np.abs(a.positions - b.positions).max() <= 1e-12
    a2 = plain.equilibrium(rest * 0.9, start=a)
    b2 = zero.equilibrium(rest * 0.9, start=b)
    assert np.abs(a2.positions - b2.positions).max() <= 1e-12
    assert b2.solution.evaluation.friction is None


def test_friction_solves_on_the_numpy_reference_and_says_so(models) -> None:
    assert models["friction"].kernel is None
    assert "numpy" in backend.backend_in_use().split("+")
    # Said once on stderr, in a process of its own (the notice is once per process).
    script = ("import copy, sys\n"
              "from wristctl.config import Where\n"
              "from wristctl.config.wrist import load_wrist_config, parse_wrist_config\n"
              "from wristctl.statics import WristModel, backend\n"
              f"doc = copy.deepcopy(dict(load_wrist_config({str(ROUND_POCKET)!r}).raw))\n"
              "doc['contact']['friction_coefficient'] = 1.0\n"
              "for _ in range(2):\n"
              "    WristModel.from_wrist_config(parse_wrist_config(doc, Where('t')))\n"
              "print(backend.backend_in_use())\n")
    # The kernel asked for by name: only the friction routes the model to numpy.
    env = {**os.environ, "WRISTCTL_STATICS": "numba"}
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          env=env, timeout=300, check=True)
    assert done.stdout.strip() == "numpy"
    assert done.stderr.count("contact friction (contact.friction_coefficient > 0) is "
                             "solved on the numpy reference") == 1


def test_a_cold_start_has_no_friction(models) -> None:
    rest = np.array([26.0, 30.0, 34.0, 30.0]) * MM
    a = models["plain"].equilibrium(rest)
    b = models["friction"].equilibrium(rest)
    assert b.solution.evaluation.friction is None
    assert np.abs(a.positions - b.positions).max() <= 1e-9  # the two backends' agreement


def _perturbed(eq, scale_m: float, seed: int):
    """``eq``'s pose moved by random translations of ``scale_m`` and rotations of
    ``scale_m`` over a 25 mm lever (both free bodies)."""
    rng = np.random.default_rng(seed)
    positions = eq.positions + rng.uniform(-scale_m, scale_m, eq.positions.shape)
    turn = rng.uniform(-1.0, 1.0, eq.positions.shape) * scale_m / (25 * MM)
    return positions, matrix_from_rotation_vector(turn) @ eq.rotations


@pytest.mark.parametrize(("opened", "scale", "regime"), [
    (False, 0.2 * SLIP, "stick"), (False, 30 * SLIP, "slide"),
    (True, 0.2 * SLIP, "stick"), (True, 30 * SLIP, "slide")])
def test_the_friction_energy_has_its_exact_gradient_and_hessian(models, limits, opened,
                                                                 scale, regime) -> None:
    model = models["friction"]
    if opened:  # through-openings with 0.5 mm of clearance: cylinder contacts
        doc = copy.deepcopy(dict(model.config.raw))
        for body in ("forearm", "palm"):
            doc["contact"]["plates"][body]["opening_diameter_m"] = 21 * MM
        model = WristModel.from_wrist_config(parse_wrist_config(doc, Where("<test>")))
    geom = model.geometry
    eq = limits(model)
    cs = geom.contacts
    ev0 = eq.solution.evaluation
    fs = friction_state(cs, eq.rotations, ev0.contact, ev0.contact_forces)
    assert fs is not None
    if opened:
        assert np.any(cs.cylinder[fs.index] != 0.0), "a wall contact must be anchored"
    positions, rotations = _perturbed(eq, scale, seed=3)
    rest, g, z3 = eq.rest_length_all, eq.gravity, np.zeros(3)
    ev = evaluate(geom, positions, rotations, rest, g, z3, z3, friction=fs)
    slip = np.linalg.norm(ev.friction.slip, axis=1)
    eps = fs.slip_m
    assert (np.all(slip < 0.8 * eps) if regime == "stick" else np.all(slip > 1.5 * eps))

    def state(q: np.ndarray):
        q = q.reshape(2, 6)
        return positions + q[:, :3], matrix_from_rotation_vector(q[:, 3:]) @ rotations

    def D(q: np.ndarray) -> float:
        e = evaluate(geom, *state(q), rest, g, z3, z3, gradient=False, friction=fs)
        return e.friction.energy

    def grad(q: np.ndarray) -> np.ndarray:
        return evaluate(geom, *state(q), rest, g, z3, z3, friction=fs).friction.gradient

    # Steps: a slip change of h moves no contact across ε (slip stays ≥ 0.2 ε from it),
    # so the central differences' error is O(h²) of smooth terms plus rounding
    # O(ε_mach D / h): both far below the 1e-6 relative tolerance.
    basis = np.eye(12)
    h = 1e-9
    g_fd = np.array([(D(h * e) - D(-h * e)) / (2 * h) for e in basis])
    gref = ev.friction.gradient
    assert np.abs(g_fd - gref).max() <= 1e-6 * np.abs(gref).max()
    H_fd = np.array([(grad(h * e) - grad(-h * e)) / (2 * h) for e in basis]).T
    H = ev.friction.hessian(geom.n_free)
    assert np.abs(H - H.T).max() <= 1e-12 * np.abs(H).max()
    # The re-centred coordinates' difference quotient has a skew part (the moment of
    # the friction forces); the symmetric part is the Hessian.
    assert np.abs(0.5 * (H_fd + H_fd.T) - H).max() <= 1e-6 * np.abs(H).max()
    # The total carries the term: evaluate's Hessian with friction minus without.
    bare = evaluate(geom, positions, rotations, rest, g, z3, z3)
    np.testing.assert_allclose(ev.hessian - bare.hessian, H, atol=1e-9 * np.abs(H).max())
    np.testing.assert_allclose(ev.gradient - bare.gradient, gref,
                               atol=1e-9 * np.abs(gref).max())


def _tangential_load(model, eq, load_N: float):
    """Equilibrium from ``eq`` with a force ``load_N`` along +x (in the forearm's face)
    at the palm origin, the tendons unchanged."""
    wrench = np.array([load_N, 0.0, 0.0, 0.0, 0.0, 0.0])
    return model.equilibrium(eq.tendon_rest_lengths, gravity=eq.gravity, wrench=wrench,
                             start=eq)


def test_a_load_below_the_friction_limit_sticks(models, limits) -> None:
    # A resting state without friction history (the frictionless model's limit): the
    # friction model anchors its contacts there with no tangential force.
    rest = limits(models["plain"])
    assert rest.active_contacts == ("palm-forearm",)
    N = float(rest.contact_forces.sum())  # the palm's rim on the forearm
    load = 0.3 * MU * N

    def slip(load_N):
        eq = _tangential_load(models["friction"], rest, load_N)
        return np.linalg.norm(eq.solution.evaluation.friction.slip, axis=1)

    s = slip(load)
    # The contacts stick: slips well below ε, of about load / (μN/ε) (the friction
    # spring).  Not equal to it: the load at the palm origin also turns the palm about
    # its rim, and the tendons' lever geometry shares the load between the two points
    # unevenly (0.7 and 1.1 times the estimate here); a factor 2 bounds that.
    assert s.max() < 0.5 * SLIP
    expected = load / (MU * N / SLIP)
    assert 0.5 * expected < s.mean() < 2.0 * expected
    # A spring: linear in the load while the palm's turn stays small (0.1 μN: 1.4 mm
    # at the palm origin; the residual is the geometry's second order).
    np.testing.assert_allclose(slip(0.05 * N), 0.5 * slip(0.1 * N), rtol=1e-3)
    # Without friction the same load slides the rim point on the forearm's face by
    # millimetres (the contact point of the palm on the fixed forearm: its world
    # displacement in the face is its slip).
    cs = models["plain"].geometry.contacts
    on_forearm = np.flatnonzero((rest.contact_forces > 0.0)
                                & (cs.plane_body == models["plain"].geometry.n_free))
    assert on_forearm.size
    plain = _tangential_load(models["plain"], rest, load)
    moved = (plain.contact_points_world() - rest.contact_points_world())[on_forearm, :2]
    assert np.linalg.norm(moved, axis=1).min() > 100 * SLIP


def test_an_equilibrium_solved_again_from_itself_stays(models, limits) -> None:
    # The start's friction force carries over (its anchors follow their return map),
    # so a converged state is a fixed point of the solve with its own inputs.
    model = models["friction"]
    rest = limits(model)
    pushed = _tangential_load(model, rest, 0.3 * MU * float(rest.contact_forces.sum()))
    again = model.equilibrium(pushed.tendon_rest_lengths, gravity=pushed.gravity,
                              wrench=pushed.wrench, start=pushed)
    assert np.abs(again.positions - pushed.positions).max() <= 1e-9
    assert again.iterations <= 1


def test_a_load_above_the_friction_limit_slides_at_the_coulomb_force(models, limits
                                                                     ) -> None:
    model = models["friction"]
    rest = limits(model)
    N = float(rest.contact_forces.sum())
    loaded = _tangential_load(model, rest, 1.5 * MU * N)
    fr = loaded.solution.evaluation.friction
    slip = np.linalg.norm(fr.slip, axis=1)
    assert np.all(slip > 10 * SLIP)
    # Sliding: each contact's friction force is its lagged μλ (the gradient of
    # μλ(|u| − ε/2) in u has the norm μλ), along the slip.
    lam = rest.contact_forces[rest.contact_forces > 0.0]
    force = MU * lam[:, None] * fr.slip / slip[:, None]
    e = loaded.solution.evaluation
    assert np.allclose(np.linalg.norm(force, axis=1), MU * lam, rtol=1e-12)
    assert e.friction.energy == pytest.approx(float(MU * lam @ (slip - 0.5 * SLIP)),
                                              rel=1e-12)


def test_friction_makes_the_equilibrium_depend_on_the_path(models, limits) -> None:
    out = {}
    for name in ("plain", "friction"):
        model = models[name]
        rest = limits(model)
        N = float(rest.contact_forces.sum())
        pushed = _tangential_load(model, rest, 1.5 * N)
        # The same inputs (the limit's rest lengths, no load) from two warm starts: the
        # limit itself, and the pushed state.
        direct = model.equilibrium(rest.tendon_rest_lengths, start=rest)
        back = model.equilibrium(rest.tendon_rest_lengths, start=pushed)
        out[name] = float(np.abs(direct.positions - back.positions).max())
    assert out["plain"] <= 1e-9  # one equilibrium: the solver's tolerance
    assert out["friction"] > 100 * SLIP  # friction holds the palm where it was pushed


@pytest.mark.parametrize(("key", "value", "words"), [
    ("friction_coefficient", -0.1, ">= 0"), ("friction_coefficient", "high",
                                               "expected a number"),
    ("friction_coefficient", True, "expected a number"),
    ("friction_slip_m", 0.0, "> 0"), ("friction_slip_m", -1e-4, "> 0"),
    ("friction_slip_m", [1e-4], "expected a number")])
def test_bad_friction_values_are_refused_naming_the_key(models, key, value, words) -> None:
    with pytest.raises(ConfigError) as exc:
        _friction(models["plain"], **{key: value})
    assert key in str(exc.value) and words in str(exc.value)


@pytest.mark.parametrize(("key", "value"), [("friction_coefficient", 3.0),
                                          ("friction_slip_m", 0.1)])
def test_unusual_friction_values_are_read_with_a_warning(models, key, value) -> None:
    """Inside the hard bounds but outside the plausible range (0.1 m written for
    0.1 mm): read, with a warning naming the key."""
    with pytest.warns(UserWarning, match=f"contact.{key}.*unusual"):
        model = _friction(models["plain"], **{key: value})
    assert getattr(model.geometry.contacts, key) == value


def test_cli_paper_runs_with_friction_and_refuses_a_bad_coefficient(capsys) -> None:
    from wristctl.cli import main as cli_main

    assert cli_main(["paper", "--config", str(ROUND_POCKET), "--friction", "1",
                     "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["friction_coefficient"] == 1.0
    assert {r["key"] for r in doc["rows"]} >= {"cone_deflection_deg", "radial_10_N_per_m"}
    assert cli_main(["paper", "--config", str(ROUND_POCKET), "--friction", "-0.5"]) != 0
    err = capsys.readouterr().err
    assert "friction_coefficient" in err and ">= 0" in err


def test_cli_statics_says_a_single_solve_has_no_friction(tmp_path, capsys) -> None:
    """``wristctl statics`` is one solve from the assembly pose: with friction on it
    says that friction acts through a history and that this answer has none."""
    import yaml

    from wristctl.cli import main as cli_main

    doc = yaml.safe_load(ROUND_POCKET.read_text())
    doc["contact"]["friction_coefficient"] = MU
    path = tmp_path / "wrist.yaml"
    path.write_text(yaml.safe_dump(doc))
    assert cli_main(["statics", "--config", str(path), "--tendons", "0", "30", "60",
                     "30", "--json"]) == 0
    captured = capsys.readouterr()
    assert "single solve from the assembly pose has none" in captured.err
    assert json.loads(captured.out)["palm"]["position_m"]
    assert cli_main(["statics", "--config", str(ROUND_POCKET), "--json"]) == 0
    assert "friction" not in capsys.readouterr().err
