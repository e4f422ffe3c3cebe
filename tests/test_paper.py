"""The paper's experiments on the model: definitions, properties and the pinned targets."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from wristctl.cli import main as cli_main
from wristctl.paper import (
    TARGET_BY_KEY,
    TARGETS,
    Target,
    cone_rest_lengths,
    drive,
    loaded_stiffness,
    palm_centre,
    reproduce,
    rom_at,
)
from wristctl.paths import default_config_file
from wristctl.statics import WristModel

MM = 1e-3


@pytest.fixture(scope="module")
def model() -> WristModel:
    return WristModel.from_config()  # the default: the identified Table 2 model


@pytest.fixture(scope="module")
def rep(model):
    return reproduce(model)


def test_cone_rest_lengths_follow_eq_9() -> None:
    t = np.array([0.0, math.pi / 4.0])  # f t = 0 and π/2 at f = 2 rad/s
    q = cone_rest_lengths(t, 0.03, 0.03, 2.0)
    # i = 1..4 with phase 2πi/4: q1 = q_n + A cos(ft), q3 = q_n − A cos(ft), q2/q4 ∓ sin.
    assert q[0] == pytest.approx([0.06, 0.03, 0.0, 0.03], abs=1e-15)
    assert q[1] == pytest.approx([0.03, 0.0, 0.03, 0.06], abs=1e-15)
    assert np.all(cone_rest_lengths(t, 0.01, 0.03) >= 0.0)  # a cable is never shorter than 0


def test_target_tolerances() -> None:
    t = Target("k", "k", 100.0, "N/m", 0.2, True, "-")
    assert t.passes(119.9) and not t.passes(120.1) and not t.passes(math.nan)
    a = Target("a", "a", 30.0, "deg", 5.0, False, "-")
    assert a.passes(25.0) and not a.passes(24.9)
    assert Target("n", "n", 1.0, "-", None, False, "-").passes(7.0) is None


def test_loading_method_is_the_tangent_stiffness_at_the_palm_centre(model) -> None:
    # Fig. 8: force at the palm centre, displacement along it, palm free to rotate.
    # For a small load it must equal 1/(nᵀ C n) with C the compliance of the centre
    # point: J K⁻¹ Jᵀ, J = [I, −[a]×] (δx = δr + δφ × a).
    eq = drive(model, [20 * MM] * 4)
    a = palm_centre(eq) - eq.palm_position
    S = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    J = np.hstack([np.eye(3), -S])
    C = J @ np.linalg.inv(eq.palm_stiffness_matrix) @ J.T
    for n in (np.array([0, 0, 1.0]), np.array([1.0, 0, 0]), np.array([1.0, 1, 0]) / 2**0.5):
        assert loaded_stiffness(model, eq, n, load_N=1e-3) == pytest.approx(
            1.0 / (n @ C @ n), rel=2e-3)


def test_rom_is_the_last_amplitude_without_collision_or_slack(model) -> None:
    q_n = 22 * MM
    rom, amp, why = rom_at(model, q_n, model.config.limits.tension_min_N)
    assert why in ("collision", "tension", "rest length 0")
    inside = drive(model, [q_n - amp, q_n, q_n + amp, q_n], drive(model, [q_n] * 4))
    assert not inside.active_contacts
    assert inside.tendon_tensions.min() > model.config.limits.tension_min_N
    if why != "rest length 0":
        beyond = drive(model, [q_n - amp * 1.01 - 1e-5, q_n, q_n + amp * 1.01 + 1e-5, q_n],
                       inside, steps=2)
        assert beyond.active_contacts or beyond.tendon_tensions.min() <= 0.2
    assert 0.0 < rom < math.radians(60)


def test_cone_is_symmetric_and_twist_free(rep) -> None:
    c = rep.cone
    # Four-fold symmetry of the drive: the deflection repeats every quarter period.
    d = c.deflection_rad[:-1]
    quarter = len(d) // 4
    assert np.allclose(d, np.roll(d, quarter), atol=2e-3)
    # Q_z (the paper's Q_y) stays small against the tilt components: a quaternion joint.
    tilt = np.hypot(c.quaternions[:, 1], c.quaternions[:, 2])
    assert rep.values["cone_twist_max"] < 0.05 * tilt.min()


def test_cli_paper_json_is_the_reproduction(rep, capsys) -> None:
    assert cli_main(["paper", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    rows = {r["key"]: r for r in doc["rows"]}
    assert set(rows) == {t.key for t in TARGETS} | {"double_above_single", "rom_monotone"}
    for key, value in rep.values.items():
        if math.isnan(value):  # e.g. a stiffness outside the model's range
            assert rows[key]["model"] is None and rows[key]["pass"] is False
            continue
        assert rows[key]["model"] == pytest.approx(value, rel=1e-9, abs=1e-12)
        if rows[key]["pass"] is not None:
            assert rows[key]["pass"] == TARGET_BY_KEY[key].passes(value)
    assert "N/cm" in doc["stiffness_unit_note"]


def test_statics_plot_draws_any_state(tmp_path, capsys) -> None:
    out = tmp_path / "state.png"
    assert cli_main(["statics", "--config", str(default_config_file("wrist.yaml")),
                     "--tendons", "0", "30", "60", "30", "--plot", str(out)]) == 0
    text = capsys.readouterr().out
    assert "active contacts" in text and f"plot written to {out}" in text
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_inverse_kinematics_reports_a_contact_as_the_limit(model) -> None:
    from wristctl.kinematics.inverse import InverseKinematics

    ik = InverseKinematics(model, progress=False)
    r = ik.stiffness_range([0.25, 0.0])
    # Stiffer means a palm closer to the forearm: the tilt's upper stiffness bound is
    # where the plates touch (Fig. 10's trade-off), and it is named as such.
    assert r.binding_max == "body contact"
    from wristctl.errors import UnreachableTarget

    with pytest.raises(UnreachableTarget, match="body contact"):
        ik.solve(np.array([0.25, 0.0]), 1.1 * r.k_max_N_per_m)
    # The workspace names it too: just past the largest tilt at that stiffness.
    from wristctl.cli.workspace_cmd import bound_by

    assert bound_by(ik, 0.0, 0.25, r.k_max_N_per_m, 1.0, "exact") == "body contact"


# The targets on the shipped default config/wrist.yaml.  A target this
# model does not reach is a strict xfail naming the conflict (docs/paper.md, *Reproducing
# the paper*): it fails the suite the day it is reached, so the table gets updated.
MISSED = {
    "radial_10_N_per_m": "no contact rests at neutral, and the springs and tendons alone give "
                         "1098 N/m at 10 mm (-37 %); the network reaches 1744 N/m only with "
                         "tendons about 2300 N/m, which more than double the axial stiffness "
                         "(docs/paper.md, Identification)",
    "radial_10_1N_N_per_m": "as radial_10_N_per_m: the same 1098 N/m under 1 N (no resting "
                            "contact, so the test load does not matter)",
    "radial_growth": "follows radial_10_N_per_m: x7.4 against x10.7 (-31 %)",
    "rom_at_1300_deg": "Fig. 10's curve is smooth and monotone, but its stiffness is low "
                       "at every rest length (as radial_10_N_per_m): 4.3 deg at 1098 N/m "
                       "(10 mm), 2.1 deg at 1269 N/m (8 mm), so 1.9 deg at 1300 N/m",
}


@pytest.mark.parametrize("key", [t.key for t in TARGETS if t.tolerance is not None]
                         + ["double_above_single", "rom_monotone"])
def test_paper_target(rep, key, request) -> None:
    if key in MISSED:
        request.applymarker(pytest.mark.xfail(reason=MISSED[key], strict=True))
    row = {r["key"]: r for r in rep.rows()}[key]
    assert row["pass"], f"{row['label']}: model {row['model']} against paper {row['paper']}"


def test_the_corners_reading_of_table_2() -> None:
    """Tendon nodes on the corners of the 50 mm square, carpal nodes on the corners of its
    20 x 20 x 60 mm box, round plates through the nodes with through-openings, the cap
    on the four tendons; the carpal node height is the box's, whatever is asked."""
    from wristctl.config.wrist import load_wrist_config
    from wristctl.paper import TABLE2, Unstated, table2_document, table2_model

    base = dict(load_wrist_config().raw)
    p = Unstated("corners", 856.0, 0.026, 0.02, 0.0083, 1e6, 14.0, 0.05)
    doc = table2_document(base, p)
    r = math.hypot(*doc["nodes"]["N1"]["position_m"][:2])
    assert r == pytest.approx(0.5 * TABLE2["w_m"] * math.sqrt(2.0), rel=1e-12)
    n9 = doc["nodes"]["N9"]["position_m"]
    assert n9 == pytest.approx([0.01, 0.01, -0.03], abs=1e-12)  # a corner of the box
    plates = doc["contact"]["plates"]
    assert all(pl["width_m"] == pytest.approx(2.0 * r) for pl in plates.values())
    assert all(pl["opening_diameter_m"] == 0.05 for pl in plates.values())
    tendons = [e for e in doc["elements"] if e["kind"] == "tendon"]
    assert all(e["max_tension_N"] == 14.0 for e in tendons)
    assert all("max_tension_N" not in e for e in doc["elements"] if e["kind"] != "tendon")
    m = table2_model(base, p)
    assert m.geometry.contacts.cylinder is not None
    # No cap asked: no cap written; a corners reading needs its openings.
    plain = table2_document(base, Unstated("corners", 856.0, 0.026, 0.03, 0.0083,
                                           opening_diameter_m=0.05))
    assert all("max_tension_N" not in e for e in plain["elements"])
    with pytest.raises(ValueError, match="opening_diameter_m"):
        table2_document(base, Unstated("corners", 856.0, 0.026, 0.03, 0.0083))
    with pytest.raises(ValueError, match="section must be one of"):
        table2_document(base, Unstated("hexagon"))
