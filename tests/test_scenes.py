"""Scene files: the built-ins load, and a bad file names the key and what is allowed."""

from __future__ import annotations

import itertools
import math

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from wristctl.config import Where
from wristctl.errors import ConfigError, UnreachableTarget
from wristctl.scenes import (
    builtin_scene_names,
    limit_finder,
    load_scene,
    parse_scene,
    resolve_limits,
    scene_key,
)


def test_every_experiment_of_the_paper_has_a_scene() -> None:
    assert set(builtin_scene_names()) == {"stiffen", "square", "diagonal", "wave", "cone",
                                          "loaded-wave"}
    for name in builtin_scene_names():
        scene = load_scene(name)
        assert scene.name == name


def test_scenes_state_what_they_need() -> None:
    stiffen = load_scene("stiffen")
    assert stiffen.space == "motor" and stiffen.moves == ("M3",) and stiffen.stiffness_changes
    steps = [w.motors[2] for w in stiffen.waypoints]
    # 2.1 mm of nut travel = 4.2 mm of tendon shortening (pulley ratio 2).
    assert [round((b - a) * 1e3, 6) for a, b in itertools.pairwise(steps[:5])] == [2.1] * 4
    assert load_scene("cone").pattern is not None
    loaded = load_scene("loaded-wave")
    assert loaded.load is not None and loaded.gravity_m_s2 == (0.0, -9.81, 0.0)
    assert load_scene("square").load is None


def _scene(**overrides) -> dict:
    doc = {"name": "t", "space": "motor", "moves": ["M1"], "stiffness_changes": False,
           "waypoints": [{"m1_deg": 10.0, "dwell_s": 1.0}, {"m1_deg": 0.0}]}
    doc.update(overrides)
    return doc


def _limit_scene(drop: str | None = None, **overrides) -> dict:
    """A task scene that goes to the limit about +x and about +y."""
    doc = {"name": "t", "space": "task", "moves": ["M1", "M2", "M3"],
           "tilt_fraction_of_limit": 0.8,
           "waypoints": [{"tilt_deg": [0.0, 0.0], "stiffness_N_per_m": 250.0},
                         {"limit_azimuth_deg": 0.0}, {"limit_azimuth_deg": 90.0}]}
    doc.update(overrides)
    doc.pop(drop, None)
    return doc


@pytest.mark.parametrize(
    ("doc", "key", "phrase"),
    [
        (_scene(space="joint"), "space", "choose one of ['task', 'motor']"),
        (_scene(moves=["M4"]), "moves[0]", "choose one of"),
        (_scene(moves=["M2"]), "moves", "the waypoints move ['M1']"),
        (_scene(colour="red"), "colour", "unknown key"),
        (_scene(waypoints=[{"m1_deg": "ten"}]), "waypoints[0].m1_deg", "expected a number"),
        (_scene(waypoints=[{"m1_deg": 1.0, "dwell_s": -1}]), "waypoints[0].dwell_s", ">= 0"),
        (_scene(waypoints=[{"m1_deg": 1.0}], pattern={"type": "cone"}), "<document>",
         "exactly one of"),
        (_scene(moves=["M3"], waypoints=[{"m3_mm": 2.0}]), "stiffness_changes",
         "set stiffness_changes: true"),
        ({"name": "t", "space": "task", "moves": ["M1", "M3"],
          "waypoints": [{"tilt_deg": [10.0, 0.0]}]}, "waypoints[0].stiffness_N_per_m",
         "must give a stiffness"),
        ({"name": "t", "space": "task", "moves": ["M1", "M3"],
          "waypoints": [{"tilt_deg": [95.0, 0.0], "stiffness_N_per_m": 500.0}]},
         "waypoints[0].tilt_deg", "below 90 deg"),
        ({"name": "t", "space": "task", "moves": ["M1", "M2"],
          "pattern": {"type": "cone", "amplitude_mm": 5, "period_s": 3, "cycles": 1}},
         "pattern", "motor space"),
        (_scene(mount={"gravity_m_s2": [0, 0]}), "mount.gravity_m_s2", "expected 3 numbers"),
        (_scene(load={"mass_kg": 0}), "load.mass_kg", "must be > 0"),
        (_scene(ik_method="fast"), "ik_method", "choose one of"),
        (_limit_scene(drop="tilt_fraction_of_limit"), "tilt_fraction_of_limit",
         "a number in (0, 1]"),
        (_limit_scene(tilt_fraction_of_limit=1.5), "tilt_fraction_of_limit",
         "must be in (0, 1], got 1.5"),
        (_limit_scene(tilt_fraction_of_limit=0.0), "tilt_fraction_of_limit", "must be > 0"),
        (_limit_scene(waypoints=[{"tilt_deg": [0.0, 0.0], "stiffness_N_per_m": 250.0}]),
         "tilt_fraction_of_limit", "no waypoint gives limit_azimuth_deg"),
        (_limit_scene(waypoints=[{"tilt_deg": [0.0, 0.0], "limit_azimuth_deg": 0.0,
                                  "stiffness_N_per_m": 250.0}]),
         "waypoints[0]", "exactly one of 'tilt_deg'"),
        (_limit_scene(waypoints=[{"stiffness_N_per_m": 250.0}]), "waypoints[0]",
         "exactly one of 'tilt_deg'"),
        (_limit_scene(waypoints=[{"limit_azimuth_deg": "x", "stiffness_N_per_m": 250.0}]),
         "waypoints[0].limit_azimuth_deg", "expected a number"),
        (_limit_scene(moves=["M1", "M3"]), "moves", "the waypoints move ['M2']"),
    ],
)
def test_bad_scene_names_the_key(tmp_path, doc, key, phrase) -> None:
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError) as info:
        load_scene(path)
    assert info.value.key == key
    assert phrase in info.value.problem
    assert str(path) in str(info.value)


def test_unknown_scene_lists_the_built_ins() -> None:
    with pytest.raises(ConfigError, match="built-in scenes are"):
        load_scene("tango")


def test_user_scenes_load_from_any_path(tmp_path) -> None:
    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump(_scene()))
    scene = load_scene(path)
    assert scene.waypoints[0].motors[0] == pytest.approx(math.radians(10.0))
    assert scene.waypoints[1].motors[0] == 0.0


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.floats(-60, 60), st.floats(-60, 60), st.floats(-5, 10),
                          st.floats(0, 5)), min_size=1, max_size=6))
def test_valid_motor_scenes_round_trip(points) -> None:
    # Valid input: finite angles (deg), travel (mm) and non-negative dwells; 'moves'
    # lists every axis that changes and stiffness_changes says whether M3 does.
    wps = [{"m1_deg": a, "m2_deg": b, "m3_mm": c, "dwell_s": d} for a, b, c, d in points]
    moved = {"M1": any(p[0] != 0 for p in points), "M2": any(p[1] != 0 for p in points),
             "M3": any(p[2] != 0 for p in points)}
    moves = [m for m, v in moved.items() if v] or ["M1"]
    doc = {"name": "p", "space": "motor", "moves": moves, "stiffness_changes": moved["M3"],
           "waypoints": wps}
    scene = parse_scene(doc, Where("<hypothesis>"))
    for wp, (a, b, c, d) in zip(scene.waypoints, points, strict=True):
        assert wp.motors == pytest.approx((math.radians(a), math.radians(b), c * 1e-3))
        assert wp.dwell_s == d


def test_limit_waypoints_take_their_tilt_from_the_model_limit() -> None:
    scene = load_scene("square")
    assert scene.needs_limits and scene.tilt_fraction_of_limit == 0.8
    asked = []

    def limit(azimuth: float, k: float) -> float:
        asked.append((round(math.degrees(azimuth), 9), k))
        return 0.5 if abs(math.sin(azimuth)) < 0.5 else 0.4  # rad: x and y limits differ

    done = resolve_limits(scene, limit)
    assert not done.needs_limits
    assert asked == [(0.0, 250.0), (90.0, 250.0), (180.0, 250.0), (270.0, 250.0)]
    tilts = [w.tilt_rad for w in done.waypoints]
    assert tilts[0] == (0.0, 0.0) and tilts[-1] == (0.0, 0.0)
    for got, want in zip(tilts[1:5], [(0.4, 0.0), (0.0, 0.32), (-0.4, 0.0), (0.0, -0.32)],
                         strict=True):
        assert got == pytest.approx(want, rel=1e-15, abs=0.0)
    assert done.waypoints[2].limit_tilt_rad == 0.4
    key = scene_key(done, 2, 0)
    assert key.key == "waypoints[2].limit_azimuth_deg"
    assert key.value == "90 deg (tilt_fraction_of_limit 0.8: [0, 18.3346] deg)"
    assert resolve_limits(done, limit) is done  # nothing left to resolve
    with pytest.raises(UnreachableTarget, match=r"waypoint 1 .*limit_azimuth_deg = 0 deg"):
        resolve_limits(scene, lambda a, k: math.nan)


def test_the_limit_scenes_follow_the_default_model() -> None:
    # The amplitudes are the model's limits, not numbers in the files: on the default
    # mechanism the square goes to 0.8 of the ~31 deg limit about x at 250 N/m, and
    # the wave's amplitudes fall as its stiffness rises (paper 5.2 b-d).
    from wristctl.config.motors import load_motors_config
    from wristctl.statics import WristModel

    model = WristModel.from_config()
    motors = load_motors_config()
    finder = limit_finder(model, {m.name: (m.position_min, m.position_max)
                                  for m in motors.motors}, iterations=8)
    square = resolve_limits(load_scene("square"), finder)
    rx = math.degrees(square.waypoints[1].tilt_rad[0])
    assert 20.0 < rx < 27.0
    assert square.waypoints[1].tilt_rad[0] == pytest.approx(
        0.8 * square.waypoints[1].limit_tilt_rad, rel=1e-12)
    wave = resolve_limits(load_scene("wave"), finder)
    amplitudes = [w.tilt_rad[1] for w in wave.waypoints if w.limit_azimuth_rad is not None
                  and w.tilt_rad[1] > 0]
    assert len(amplitudes) == 4 and amplitudes == sorted(amplitudes, reverse=True)


def test_limit_tilts_are_cached_on_disk_by_what_they_depend_on(tmp_path, monkeypatch) -> None:
    """A run's limit searches are repeated by the next run of the same scene: the second
    finder reads them from disk; another mechanism, stiffness or azimuth searches again;
    an unreadable entry is searched again and replaced."""
    from wristctl.kinematics import InverseKinematics
    from wristctl.scenes import limit_finder
    from wristctl.statics import WristModel

    calls: list[tuple[float, float]] = []

    def counted(self, azimuth_rad, stiffness, *, limit_rad, iterations):
        calls.append((azimuth_rad, stiffness))
        return 0.1 + 0.01 * azimuth_rad + 1e-5 * stiffness

    monkeypatch.setattr(InverseKinematics, "max_tilt", counted)
    model = WristModel.from_config()
    ranges = {"M1": (-1.3, 1.3), "M2": (-1.3, 1.3), "M3": (-0.004, 0.008)}
    first = limit_finder(model, ranges, cache_dir=tmp_path)
    want = first(0.5, 250.0)
    assert first(0.5, 250.0) == want and len(calls) == 1  # in-process memo
    again = limit_finder(model, ranges, cache_dir=tmp_path)
    assert again(0.5, 250.0) == want and len(calls) == 1  # from disk
    assert again(0.5, 250.0 * (1 + 1e-15)) == want and len(calls) == 1  # last-bit noise
    again(0.5, 260.0)
    again(0.6, 250.0)
    assert len(calls) == 3
    limit_finder(model, {**ranges, "M1": (-1.0, 1.0)}, cache_dir=tmp_path)(0.5, 250.0)
    assert len(calls) == 4  # other motor limits
    overlay = tmp_path / "stiffer.yaml"
    overlay.write_text("elements: [{name: q5, stiffness_N_per_m: 880.0}]\n")
    other = WristModel.from_config(overlays=(overlay,))
    limit_finder(other, ranges, cache_dir=tmp_path)(0.5, 250.0)
    assert len(calls) == 5  # another mechanism
    for entry in tmp_path.glob("limit-tilt-*.json"):
        entry.write_text("{not json")
    assert limit_finder(model, ranges, cache_dir=tmp_path)(0.5, 250.0) == want
    assert len(calls) == 6  # unreadable: searched again
    assert limit_finder(model, ranges, cache_dir=tmp_path)(0.5, 250.0) == want
    assert len(calls) == 6  # and replaced
