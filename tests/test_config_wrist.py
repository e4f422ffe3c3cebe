"""Loading and validating config/wrist.yaml: every bad input names file, key and rule."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml

from wristctl.config import Where, default_config_file, load_wrist_config, merge_overlay
from wristctl.errors import ConfigError
from wristctl.statics import WristModel

DEFAULT = default_config_file("wrist.yaml")


def _base() -> dict:
    return yaml.safe_load(DEFAULT.read_text())


def _write(tmp_path: Path, doc: dict | str, name: str = "wrist.yaml") -> Path:
    p = tmp_path / name
    p.write_text(doc if isinstance(doc, str) else yaml.safe_dump(doc, sort_keys=False))
    return p


def _error(tmp_path: Path, doc: dict | str) -> ConfigError:
    path = _write(tmp_path, doc)
    with pytest.raises(ConfigError) as info:
        WristModel.from_config(path)
    assert str(path) in str(info.value), "the error must name the file"
    return info.value


def test_default_config_loads_with_the_papers_names() -> None:
    cfg = load_wrist_config()
    assert [e.name for e in cfg.elements] == [f"q{i}" for i in range(1, 21)]
    assert sorted(n.name for n in cfg.nodes) == sorted(f"N{i}" for i in range(1, 17))
    assert [b.name for b in cfg.free_bodies] == ["carpal", "palm"]
    assert cfg.body("palm").mass_kg == pytest.approx(0.163)
    assert cfg.body("carpal").mass_kg == pytest.approx(0.244)
    assert [e.name for e in cfg.tendons] == ["q1", "q2", "q3", "q4"]
    assert all(e.stiffness_N_per_m == 800.0 for e in cfg.elements if e.kind == "spring")


def test_config_is_frozen() -> None:
    cfg = load_wrist_config()
    with pytest.raises(AttributeError):
        cfg.elements[0].stiffness_N_per_m = 1.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("mutate", "key", "phrase"),
    [
        (lambda d: d["bodies"]["palm"].__setitem__("mass_kg", "heavy"),
         "bodies.palm.mass_kg", "expected a number"),
        (lambda d: d["bodies"]["palm"].__setitem__("mass_kg", 0.0),
         "bodies.palm.mass_kg", "must be > 0"),
        (lambda d: d["bodies"]["carpal"].__setitem__("mass_kg", -1.0),
         "bodies.carpal.mass_kg", "must be > 0"),
        (lambda d: d["elements"][4].__setitem__("stiffness_N_per_m", 0),
         "elements[4].stiffness_N_per_m", "must be > 0"),
        (lambda d: d["elements"][4].__setitem__("stiffness_N_per_m", "2.0e4"),
         "elements[4].stiffness_N_per_m", "expected a number"),
        (lambda d: d["elements"][0].__setitem__("rest_length_m", -0.03),
         "elements[0].rest_length_m", "must be >= 0"),
        (lambda d: d["elements"][4].__setitem__("rest_length_m", 0.0),
         "elements[4].rest_length_m", "must be > 0"),
        (lambda d: d["elements"][1].__setitem__("name", "q1"),
         "elements[1].name", "duplicate element name"),
        (lambda d: d["elements"][2].__setitem__("nodes", ["N3", "N99"]),
         "elements[2].nodes[1]", "unknown node 'N99'"),
        (lambda d: d["elements"][2].__setitem__("nodes", ["N3"]),
         "elements[2].nodes", "expected exactly 2"),
        (lambda d: d["elements"][2].__setitem__("kind", "strut"),
         "elements[2].kind", "choose one of ['tendon', 'spring']"),
        (lambda d: d["elements"][2].__setitem__("colour", "red"),
         "elements[2].colour", "unknown key"),
        (lambda d: d.pop("limits"), "<document>", "missing required key(s) ['limits']"),
        (lambda d: d.__setitem__("gravity_m_s2", [0, 0]), "gravity_m_s2", "expected 3 numbers"),
        (lambda d: d["nodes"]["N5"].__setitem__("body", "hand"),
         "nodes.N5.body", "choose one of"),
        (lambda d: d["bodies"]["palm"].__setitem__("fixed", "no"),
         "bodies.palm.fixed", "expected true or false"),
        (lambda d: d["bodies"]["palm"].__setitem__("assembly_quaternion_wxyz", [1, 1, 0, 0]),
         "bodies.palm.assembly_quaternion_wxyz", "unit quaternion"),
        (lambda d: d["limits"].__setitem__("tension_max_N", 0.1),
         "limits.tension_max_N", "must exceed tension_min_N"),
        (lambda d: d["transmission"]["capstans"].__setitem__("M1", ["q3", "q9"]),
         "transmission.capstans.M1[1]", "choose one of"),
        (lambda d: d["elements"][0].__setitem__("nodes", ["N9", "N10"]),
         "elements[0].nodes", "must join two bodies"),
    ],
)
def test_invalid_values_name_the_key_and_the_rule(tmp_path, mutate, key, phrase) -> None:
    doc = _base()
    mutate(doc)
    err = _error(tmp_path, doc)
    assert err.key == key
    assert phrase in err.problem


def test_duplicate_yaml_keys_are_an_error(tmp_path) -> None:
    text = DEFAULT.read_text().replace(
        "  N16: {body: carpal", "  N15: {body: palm, position_m: [0, 0, 0]}\n  N16: {body: carpal"
    )
    err = _error(tmp_path, text)
    assert "duplicate key 'N15'" in err.problem


def test_not_yaml_is_an_error(tmp_path) -> None:
    err = _error(tmp_path, "bodies: [unclosed\n")
    assert "invalid YAML" in err.problem


def test_missing_file_is_a_config_error(tmp_path) -> None:
    with pytest.raises(ConfigError, match="cannot read file"):
        load_wrist_config(tmp_path / "absent.yaml")


def test_no_self_stress_means_no_stable_equilibrium_at_neutral(tmp_path) -> None:
    # Springs longer than the gaps they span carry no load: nothing holds the carpal.
    doc = _base()
    for el in doc["elements"]:
        if el["kind"] == "spring":
            el["rest_length_m"] = 0.06
    doc["gravity_m_s2"] = [0.0, 0.0, 0.0]
    err = _error(tmp_path, doc)
    assert err.key == "elements"
    assert "neutral" in err.problem


def test_collapsed_mechanism_is_rejected(tmp_path) -> None:
    # A carpal that does not reach past the node planes (Δh < 0) lets the springs
    # pull the palm down through the tendons' slack: no tensegrity at neutral.
    doc = _base()
    for node in doc["nodes"].values():
        if node["body"] == "carpal":
            node["position_m"][2] = 0.004 * (1 if node["position_m"][2] > 0 else -1)
    err = _error(tmp_path, doc)
    assert "neutral" in err.problem


def test_overlay_changes_only_what_it_names(tmp_path) -> None:
    overlay = _write(tmp_path, {"elements": [{"name": "q5", "stiffness_N_per_m": 880.0}],
                                "bodies": {"palm": {"mass_kg": 0.2}}}, "plant.yaml")
    cfg = load_wrist_config(None, (overlay,))
    by_name = {e.name: e for e in cfg.elements}
    assert by_name["q5"].stiffness_N_per_m == 880.0
    assert by_name["q6"].stiffness_N_per_m == 800.0
    assert cfg.body("palm").mass_kg == 0.2
    assert str(overlay) in cfg.source


@pytest.mark.parametrize(
    ("overlay", "key"),
    [
        ({"elements": [{"name": "q99", "stiffness_N_per_m": 1.0}]}, "elements[0].name"),
        ({"bodies": {"hand": {"mass_kg": 1.0}}}, "bodies.hand"),
        ({"elements": [{"stiffness_N_per_m": 1.0}]}, "elements[0]"),
    ],
)
def test_overlay_cannot_add_unknown_names(tmp_path, overlay, key) -> None:
    path = _write(tmp_path, overlay, "bad_overlay.yaml")
    with pytest.raises(ConfigError) as info:
        load_wrist_config(None, (path,))
    assert info.value.key == key
    assert str(path) in str(info.value)


def test_merge_overlay_does_not_modify_the_base() -> None:
    base = _base()
    before = copy.deepcopy(base)
    merge_overlay(base, {"elements": [{"name": "q1", "rest_length_m": 0.02}]}, Where("o"))
    assert base == before


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from wristctl.config.wrist import parse_wrist_config  # noqa: E402


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    element=st.integers(0, 19),
    key=st.sampled_from(["stiffness_N_per_m", "rest_length_m"]),
    value=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=3),
                    st.none(), st.booleans()),
)
def test_element_values_are_accepted_exactly_when_valid(element, key, value) -> None:
    # Validity rule: a finite real number > 0 (booleans and strings are not numbers)
    # up to the key's hard bound; a tendon's rest length may also be 0 (a cable of
    # force k·L).
    from wristctl.config.wrist import LENGTH_M, STIFFNESS_N_PER_M

    doc = copy.deepcopy(_base())
    doc["elements"][element][key] = value
    zero_ok = key == "rest_length_m" and doc["elements"][element]["kind"] == "tendon"
    high = STIFFNESS_N_PER_M[1] if key == "stiffness_N_per_m" else LENGTH_M[1]
    valid = (isinstance(value, float) and value == value and abs(value) != float("inf")
             and (value > 0 or (zero_ok and value == 0)) and value <= high)
    if valid:
        cfg = parse_wrist_config(doc, Where("<hypothesis>"))
        assert getattr(cfg.elements[element], key) == value
    else:
        with pytest.raises(ConfigError) as info:
            parse_wrist_config(doc, Where("<hypothesis>"))
        assert info.value.key == f"elements[{element}].{key}"


@settings(max_examples=40, deadline=None, derandomize=True)
@given(mass=st.floats(0.01, 0.3), scale=st.floats(0.8, 2.0))
def test_valid_variants_load_and_stay_stable(mass, scale) -> None:
    # Validity rule: a palm up to about twice the paper's 0.163 kg and springs of at
    # least 0.8x their stiffness.  Heavier palms on softer springs may legitimately
    # be unstable upright (next test).
    doc = copy.deepcopy(_base())
    doc["bodies"]["palm"]["mass_kg"] = mass
    for el in doc["elements"]:
        if el["kind"] == "spring":
            el["stiffness_N_per_m"] = el["stiffness_N_per_m"] * scale
    model = WristModel.from_wrist_config(parse_wrist_config(doc, Where("<hypothesis>")))
    assert model.neutral.stable
    assert model.neutral.tendon_tensions.min() > 0


def test_a_heavy_palm_on_soft_springs_is_rejected_as_unstable(tmp_path) -> None:
    # An upright palm is an inverted pendulum on the springs: 1 kg on half-stiffness
    # springs topples (negative Hessian eigenvalue), and the loader says so.
    doc = _base()
    doc["bodies"]["palm"]["mass_kg"] = 1.0
    for el in doc["elements"]:
        if el["kind"] == "spring":
            el["stiffness_N_per_m"] *= 0.5
    err = _error(tmp_path, doc)
    assert "not stable" in err.problem and err.key == "elements"


PAPER = default_config_file("wrist.yaml")  # the identified Table 2 model


@pytest.mark.parametrize(
    ("mutate", "key", "phrase"),
    [
        (lambda c: c["plates"]["palm"].__setitem__("facing", 0.5),
         "contact.plates.palm.facing", "must be +1 or -1"),
        (lambda c: c.__setitem__("section", "hexagon"),
         "contact.section", "choose one of ['round', 'square']"),
        (lambda c: c["plates"].pop("forearm"),
         "contact.plates", "one on the fixed body 'forearm'"),
        (lambda c: c["plates"]["palm"].__setitem__("node_inset_m", 0.05),
         "contact.plates.palm.node_inset_m", "must be <= 0.03"),
        (lambda c: c["carpal"].__setitem__("body", "palm"),
         "contact.carpal.body", "choose one of ['carpal']"),
        (lambda c: c.__setitem__("stiffness_N_per_m", 0.0),
         "contact.stiffness_N_per_m", "must be > 0"),
        (lambda c: c.__setitem__("rim_points", 2), "contact.rim_points", ">= 3"),
    ],
)
def test_invalid_contact_shapes_name_the_key_and_the_rule(tmp_path, mutate, key,
                                                         phrase) -> None:
    doc = yaml.safe_load(PAPER.read_text())
    mutate(doc["contact"])
    err = _error(tmp_path, doc)
    assert err.key == key
    assert phrase in err.problem


def test_the_default_config_reads_table_2_and_carries_contact() -> None:
    cfg = load_wrist_config(PAPER)
    assert cfg.contact is not None and cfg.contact.section in ("round", "square")
    assert [p.body for p in cfg.contact.plates] == ["forearm", "palm"]
    assert cfg.contact.plates[0].width_m == 0.05 and cfg.contact.plates[0].thickness_m == 0.03
    assert (cfg.contact.carpal.width_m, cfg.contact.carpal.height_m) == (0.02, 0.06)
    assert load_wrist_config().source == cfg.source  # the default is the paper's model
