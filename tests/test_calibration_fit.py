"""calibrate fit: identification properties, and the acceptance run on the virtual wrist.

The acceptance test follows the issue: a virtual wrist whose true plant differs from
the model (screw gain −15 %, capstan gains −8 % / +5 %, zero offsets of 2.9°, −2.0°
and 0.5 mm, springs +10 %, tendons −20 %) is homed, swept and fitted; every
identifiable parameter must come back within 2 % (capstan offsets within 0.1°), and
the ``square`` scene's tracking error must fall at least 5× with the calibration.
The true plant is ``config/plants/perturbed.yaml``, a perturbation of the default
(identified) mechanism.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
import yaml

from wristctl.calibration.dwells import Dwells, extract_dwells, load_mocap
from wristctl.calibration.fit import FitOptions, fit
from wristctl.calibration.identifiability import screen, standard_uncertainties
from wristctl.calibration.overlay import read_overlays, write_overlay
from wristctl.calibration.pose_model import PoseModel
from wristctl.calibration.settings import load_calibration_settings
from wristctl.calibration.sweep import run_sweep, sweep_scene, sweep_waypoints
from wristctl.calibration.zero import zero_session
from wristctl.cli import main
from wristctl.config.motors import load_motors_config
from wristctl.config.wrist import load_wrist_config
from wristctl.errors import CalibrationError
from wristctl.kinematics import ActuationMap
from wristctl.paths import default_config_dir
from wristctl.pose import PoseSample, write_pose_csv
from wristctl.scenes import load_scene
from wristctl.session import plant_for_scene, run_scene
from wristctl.statics import WristModel
from wristctl.testing.dwells import synthetic_dwells

PLANT = default_config_dir() / "plants" / "perturbed.yaml"
def _element(doc: dict, name: str) -> dict:
    return next(e for e in doc["elements"] if e["name"] == name)


# The plant's values (perturbed.yaml) and, for what it leaves alone, the default's.
_PLANT_DOC = load_wrist_config(None, (PLANT,)).raw
TRUE_VALUES = {
    "M1.gain": 0.92, "M2.gain": 1.05, "M3.gain": 0.85,
    "springs.stiffness": float(_element(_PLANT_DOC, "q5")["stiffness_N_per_m"]),
    "tendons.stiffness": float(_element(_PLANT_DOC, "q1")["stiffness_N_per_m"]),
    "springs.free_length": float(_element(_PLANT_DOC, "q5")["rest_length_m"]),
}
TRUE_OFFSETS = {"M1.zero_offset": 0.05, "M2.zero_offset": -0.035, "M3.zero_offset": 0.0005}


def _synthetic(motors: np.ndarray, **noise: float) -> Dwells:
    return synthetic_dwells(load_wrist_config(None, (PLANT,)), motors, **noise)


def _grid(amplitude: float = 0.5, levels=(-0.002, 0.004), n: int = 3) -> np.ndarray:
    unit = np.linspace(-1.0, 1.0, n)
    return np.array([[a * amplitude, b * amplitude, d] for d in levels for a in unit
                     for b in unit])


# ------------------------------------------------------------------ pure parts
def test_screen_rejects_a_combination_and_names_its_partners() -> None:
    rng = np.random.default_rng(1)
    J = rng.normal(size=(40, 3))
    J = np.column_stack([J, 2.0 * J[:, 0] - 0.5 * J[:, 2], np.zeros(40)])
    accepted, rejected = screen(J, ["alpha", "beta", "gamma", "delta", "eps"], 1e-3)
    assert accepted == [0, 1, 2]
    assert "alpha" in rejected[3] and "gamma" in rejected[3] and "beta" not in rejected[3]
    assert "do not depend" in rejected[4]


def test_uncertainty_matches_the_linear_least_squares_covariance() -> None:
    rng = np.random.default_rng(2)
    J = rng.normal(size=(60, 4)) * np.array([1.0, 10.0, 0.1, 3.0])
    sigma2 = 0.3
    expected = np.sqrt(np.diag(np.linalg.inv(J.T @ J)) * sigma2)
    assert np.allclose(standard_uncertainties(J, sigma2), expected, rtol=1e-10)
    # A direction with no information: the parameters in it are not "exactly known".
    J[:, 3] = J[:, 1]
    std = standard_uncertainties(J, sigma2)
    assert std[1] > 1e6 and std[3] > 1e6 and std[0] < 1.0


def test_fit_recovers_a_perturbed_mechanism_from_exact_poses() -> None:
    data = _synthetic(_grid())
    result = fit([data], load_wrist_config(), options=FitOptions(min_dwells=8))
    for name, true in TRUE_VALUES.items():
        assert result.value(name) == pytest.approx(true, rel=1e-4), name
    for name, true in TRUE_OFFSETS.items():
        assert result.value(name) == pytest.approx(true, abs=1e-6), name
    assert result.after.orientation_rms_deg < 1e-4 < result.before.orientation_rms_deg
    held = {p.name: p.reason for p in result.unidentifiable}
    # Poses alone fix the springs' and tendons' stiffness only relative to the masses.
    assert "palm.mass" in held and "combination" in held["palm.mass"]
    assert "springs.stiffness" in held["palm.mass"]


def test_trial_points_without_an_equilibrium_are_rejected_steps(monkeypatch) -> None:
    """The least squares' first two trial steps find no equilibrium (as a step into
    negative rest lengths does): the trust region shrinks and the fit still ends at
    the truth; only a start without an equilibrium ends the fit."""
    calls = [0]
    residual = PoseModel.residual

    def failing(self, values):
        calls[0] += 1
        if calls[0] in (2, 3):
            raise CalibrationError("the statics has no equilibrium for dwell 0 (test)")
        return residual(self, values)

    monkeypatch.setattr(PoseModel, "residual", failing)
    texts: list[str] = []
    data = _synthetic(_grid())
    result = fit([data], load_wrist_config(), options=FitOptions(min_dwells=8),
                 progress=texts.append)
    assert calls[0] > 3
    assert any("(2 without an equilibrium, rejected)" in t for t in texts)
    for name, true in TRUE_VALUES.items():
        assert result.value(name) == pytest.approx(true, rel=1e-4), name
    for name, true in TRUE_OFFSETS.items():
        assert result.value(name) == pytest.approx(true, abs=1e-6), name

    calls[0] = 1  # the next call, the least squares' start, fails
    with pytest.raises(CalibrationError, match="no equilibrium"):
        fit([data], load_wrist_config(), options=FitOptions(min_dwells=8))


def test_fit_uncertainties_cover_the_truth_under_noise() -> None:
    """With seeded mocap noise (0.05°, 0.05 mm) the estimates scatter as their σ says."""
    data = _synthetic(_grid(n=5), noise_deg=0.05, noise_mm=0.05, seed=3)
    result = fit([data], load_wrist_config(), options=FitOptions(min_dwells=8),
                 names=["M1.gain", "M2.gain", "M3.gain", "M1.zero_offset",
                        "M2.zero_offset", "M3.zero_offset", "springs.stiffness",
                        "tendons.stiffness"])
    truth = {**TRUE_VALUES, **TRUE_OFFSETS}
    for p in result.identified:
        assert p.std is not None and p.std > 0.0
        assert abs(p.value - truth[p.name]) < 5.0 * p.std, (p.name, p.value, p.std)
    # The residual is the noise: per-axis 0.05 deg → rms of the 3-vector ≈ 0.087 deg.
    assert 0.05 < result.after.orientation_rms_deg < 0.12


def test_fit_refuses_too_few_dwells() -> None:
    data = _synthetic(_grid()[:4])
    with pytest.raises(CalibrationError, match="4 dwell"):
        fit([data], load_wrist_config(), options=FitOptions(min_dwells=8))


def test_sweep_grid_keeps_the_limits_and_centres_on_the_calibrated_zero(tmp_path) -> None:
    overlay = tmp_path / "zero.yaml"
    write_overlay(overlay, {"transmission": {"corrections": {
        "M1": {"zero_offset_rad": 0.05}, "M3": {"zero_offset_m": 0.001}}}}, ["zero"])
    model = WristModel.from_wrist_config(load_wrist_config(None, (overlay,)))
    settings = load_calibration_settings().sweep
    points, levels = sweep_waypoints(model, load_motors_config(), settings)
    pts = np.array(points)
    n = settings.grid_points
    assert len(pts) == n * n * len(settings.m3_levels_m)
    assert np.allclose(sorted({round(p, 9) for p in pts[:, 2]}),
                       [0.001 + d for d in settings.m3_levels_m])
    for lv in levels:
        sel = np.isclose(pts[:, 2], lv["m3_m"])
        assert pts[sel, 0].mean() == pytest.approx(0.05, abs=1e-12)
        assert pts[sel, 1].mean() == pytest.approx(0.0, abs=1e-12)
        assert lv["amplitude_rad"] <= settings.capstan_amplitude_rad
    steps = np.abs(np.diff(pts[:, :2], axis=0)).max(axis=1)
    assert np.all(steps <= 2.0 * max(lv["amplitude_rad"] for lv in levels) / (n - 1) + 1e-9)


# --------------------------------------------------- acceptance on the virtual wrist
@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    """Home, sweep (3 x 3 grid at three levels) and fit a perturbed virtual wrist."""
    d = tmp_path_factory.mktemp("calibration")
    plant = PLANT
    zero = zero_session(plant=[plant])
    zero_path = write_overlay(d / "zero.yaml", zero.overlay(), ["zero"])
    settings = load_calibration_settings()
    sweep = dataclasses.replace(settings.sweep, grid_points=3)
    summary = run_sweep(d / "sweep", settings=sweep, plant=[plant], calibration=[zero_path])
    assert not summary["faults"]
    base = load_wrist_config(None, (zero_path,))
    amap = ActuationMap.from_config(base)
    dwells = extract_dwells(d / "sweep", amap.motor_names, amap.motor_kinds,
                            base.gravity_m_s2, settle_fraction=sweep.settle_fraction)
    result = fit([dwells], base, options=settings.fit, base_overlay=read_overlays([zero_path]))
    cal = write_overlay(d / "cal.yaml", result.overlay, ["fitted"])
    return {"dir": d, "plant": plant, "zero": zero_path, "result": result, "cal": cal,
            "dwells": dwells}


def test_sweep_then_fit_recovers_every_identifiable_parameter(calibrated) -> None:
    result = calibrated["result"]
    identified = {p.name for p in result.identified}
    assert set(TRUE_VALUES) | set(TRUE_OFFSETS) <= identified
    for name, true in TRUE_VALUES.items():
        assert result.value(name) == pytest.approx(true, rel=0.02), name
    for name in ("M1.zero_offset", "M2.zero_offset"):
        assert abs(math.degrees(result.value(name) - TRUE_OFFSETS[name])) < 0.1, name
    assert result.value("M3.zero_offset") == pytest.approx(0.0005, abs=0.02 * 0.0005)
    # What is held is named with a reason, and left at the configured value.
    for p in result.unidentifiable:
        assert p.reason and p.value == p.nominal
    assert result.after.orientation_rms_deg < 0.01 * result.before.orientation_rms_deg


def test_an_in_family_plant_leaves_no_tilt_correction_to_speak_of(calibrated) -> None:
    """The perturbed plant is inside the fit's family: what the fit leaves is solver
    and encoder noise, and a correction of it (if cross-validation keeps one) is far
    below the 0.01 deg the square's dwells are held to here."""
    c = calibrated["result"].correction
    assert c is not None  # it was fitted, and says so in the report
    assert c.residual_rms_rad < math.radians(0.005)
    assert c.largest_rad < math.radians(0.005)
    assert "tilt correction" in calibrated["result"].table()


def test_square_tracks_at_least_five_times_better_with_the_calibration(calibrated) -> None:
    before = run_scene("square", plant=[calibrated["plant"]])
    after = run_scene("square", plant=[calibrated["plant"]], calibration=[calibrated["cal"]])
    assert not before["faults"] and not after["faults"]
    b, a = before["tracking_error_deg"], after["tracking_error_deg"]
    assert a["rms"] * 5.0 <= b["rms"]
    assert a["max_at_dwell"] * 5.0 <= b["max_at_dwell"]
    assert a["max_at_dwell"] < 0.05


def test_fit_from_a_mocap_csv_matches_the_telemetry_pose(calibrated, tmp_path) -> None:
    """The same sweep fitted from a separate motion-capture file gives the same answer."""
    sweep_dir = calibrated["dir"] / "sweep"
    import csv

    with open(sweep_dir / "telemetry.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    seen, samples = set(), []
    for r in rows:
        t = float(r["pose_t_s"])
        if t in seen or not math.isfinite(t):
            continue
        seen.add(t)
        samples.append(PoseSample(t, tuple(float(r[k]) for k in ("palm_px_m", "palm_py_m",
                                                                  "palm_pz_m")),
                                  tuple(float(r[k]) for k in ("palm_qw", "palm_qx", "palm_qy",
                                                              "palm_qz"))))
    mocap_path = tmp_path / "mocap.csv"
    write_pose_csv(samples, mocap_path)
    base = load_wrist_config(None, (calibrated["zero"],))
    amap = ActuationMap.from_config(base)
    dwells = extract_dwells(sweep_dir, amap.motor_names, amap.motor_kinds, base.gravity_m_s2,
                            mocap=load_mocap(mocap_path))
    ref = calibrated["dwells"]
    assert np.allclose(dwells.position_m, ref.position_m, atol=1e-12)
    assert np.allclose(dwells.quaternion_wxyz, ref.quaternion_wxyz, atol=1e-12)


def test_cli_fit_writes_an_overlay_that_run_ik_and_statics_load(calibrated, tmp_path,
                                                                 capsys) -> None:
    out = tmp_path / "cal.yaml"
    code = main(["calibrate", "fit", str(calibrated["dir"] / "sweep"), "--calibration",
                 str(calibrated["zero"]), "--out", str(out), "--json",
                 "--params", "M1.gain,M2.gain,M3.gain,M1.zero_offset,M2.zero_offset,"
                 "M3.zero_offset,springs.stiffness,tendons.stiffness"])
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    fitted = {p["name"]: p["value"] for p in report["parameters"]}
    assert fitted["M3.gain"] == pytest.approx(0.85, rel=0.02)
    text = out.read_text()
    assert text.startswith("# wristctl calibration overlay")
    doc = yaml.safe_load(text)
    assert doc["transmission"]["corrections"]["M3"]["gain"] == pytest.approx(0.85, rel=0.02)
    assert main(["statics", "--calibration", str(out), "--json"]) == 0
    capsys.readouterr()
    assert main(["ik", "--tilt-deg", "5", "0", "--stiffness", "300", "--calibration",
                 str(out), "--json"]) == 0
    capsys.readouterr()
    assert main(["run", "square", "--dry-run", "--calibration", str(out)]) == 0


def test_node_offsets_that_couple_the_axes_are_identified(tmp_path) -> None:
    """Palm nodes off their nominal place couple tilt about x into y (the paper's
    cross-talk); with ``node_offsets`` the fit finds them and explains the coupling."""
    nodes = {n.name: n.position_m for n in load_wrist_config().nodes}
    n5, n8 = np.array(nodes["N5"]), np.array(nodes["N8"])  # on +y and +x
    true = write_overlay(tmp_path / "nodes.yaml", {"nodes": {
        "N5": {"position_m": (n5 + np.array([0.0008, 0.0, 0.0])).tolist()},
        "N8": {"position_m": (n8 + np.array([0.0, -0.0006, 0.0])).tolist()}}},
        ["asymmetric palm"])
    data = synthetic_dwells(load_wrist_config(None, (true,)), _grid())
    nominal = fit([data], load_wrist_config(), options=FitOptions(min_dwells=8))
    result = fit([data], load_wrist_config(), options=FitOptions(min_dwells=8),
                 node_offsets=True)
    assert result.value("N5.x") == pytest.approx(0.0008, abs=1e-8)
    assert result.value("N8.y") == pytest.approx(-0.0006, abs=1e-8)
    for name in ("N6.x", "N7.y", "N5.y"):
        p = next(p for p in result.parameters if p.name == name)
        assert result.value(name) == pytest.approx(p.nominal, abs=1e-8)
    # Without node offsets the symmetric model cannot explain the data.
    assert result.after.orientation_rms_deg < 1e-5 < 1e-3 < nominal.after.orientation_rms_deg


def test_rehoming_with_the_fitted_model_finds_the_screw_zero(calibrated) -> None:
    """After a reboot, `zero` against the calibrated model lands M3 on its true zero:
    the take-up landmark no longer carries the unknown gain's error."""
    first = zero_session(plant=[calibrated["plant"]])
    again = zero_session(plant=[calibrated["plant"]], calibration=[calibrated["cal"]])
    # Nominal model: off by the gain (the take-up lies millimetres below neutral, so a
    # 15 % gain error moves it by far more than the 5 um the calibrated model reaches).
    assert abs(first.offsets["M3"] - 0.0005) > 2.5e-4
    assert again.offsets["M3"] == pytest.approx(0.0005, abs=5e-6)
    for name in ("M1", "M2"):
        assert abs(math.degrees(again.offsets[name] - TRUE_OFFSETS[f"{name}.zero_offset"])) < 0.01


def test_cli_zero_writes_offsets_that_load(tmp_path, capsys) -> None:
    out = tmp_path / "zero.yaml"
    assert main(["calibrate", "zero", "--plant", str(PLANT), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "M1 zero offset" in printed and f"wrote {out}" in printed
    zero = ActuationMap.from_config(load_wrist_config(None, (out,))).zero
    assert math.degrees(zero[0]) == pytest.approx(math.degrees(0.05), abs=0.01)
    assert math.degrees(zero[1]) == pytest.approx(math.degrees(-0.035), abs=0.01)


def test_a_loaded_sweep_makes_the_palm_mass_identifiable(tmp_path) -> None:
    """Poses fix stiffness only relative to mass; a known hung mass fixes the scale."""
    heavy = tmp_path / "heavy.yaml"
    heavy.write_text(PLANT.read_text() + "bodies:\n  palm: {mass_kg: 0.2}\n")
    true = load_wrist_config(None, (heavy,))
    unloaded = synthetic_dwells(true, _grid())
    loaded = synthetic_dwells(true, _grid(), load=(0.3, (0.0, 0.0, 0.015)), source="loaded")
    options = FitOptions(min_dwells=8)
    alone = fit([unloaded], load_wrist_config(), options=options)
    assert "palm.mass" in {p.name for p in alone.unidentifiable}
    # Held at the configured 0.163 kg, the mass drags the stiffnesses with it.
    assert abs(alone.value("springs.stiffness") / 880.0 - 1.0) > 0.05
    both = fit([unloaded, loaded], load_wrist_config(), options=options)
    assert both.value("palm.mass") == pytest.approx(0.2, rel=1e-4)
    assert both.value("springs.stiffness") == pytest.approx(880.0, rel=1e-4)
    assert both.value("tendons.stiffness") == pytest.approx(TRUE_VALUES["tendons.stiffness"],
                                                            rel=1e-4)


def test_a_loaded_horizontal_sweep_scene_carries_its_load_and_mount() -> None:
    model = WristModel.from_config()
    settings = dataclasses.replace(load_calibration_settings().sweep, grid_points=3)
    # 100 g, as the loaded wave hangs (0.3 kg across the axis slackens the default's
    # soft tendons at the -2 mm level: the sweep refuses that level then).
    scene, doc = sweep_scene(model, load_motors_config(), settings, (0.1, (0.0, 0.0, 0.015)),
                             gravity_m_s2=(0.0, -9.81, 0.0))
    assert scene.load is not None and scene.load.mass_kg == 0.1
    assert doc["load"] == {"mass_kg": 0.1, "point_m": [0.0, 0.0, 0.015]}
    assert scene.gravity_m_s2 == (0.0, -9.81, 0.0)


def test_the_plant_keeps_its_own_palm_under_a_scene_load(tmp_path) -> None:
    """A plant overlay that changes the palm, plus a scene's hung load: both count."""
    heavy = tmp_path / "heavy.yaml"
    heavy.write_text("bodies:\n  palm: {mass_kg: 0.2}\n")
    scene = load_scene("loaded-wave")
    config = plant_for_scene(scene, [heavy])
    assert config.body("palm").mass_kg == pytest.approx(0.2 + scene.load.mass_kg)
    assert config.gravity_m_s2 == scene.gravity_m_s2


def test_upright_loaded_and_horizontal_sweeps_identify_mass_and_centre_of_mass(
        tmp_path) -> None:
    """The paper's sag experiment as calibration data: with the mount turned
    horizontal the palm's centre of mass shows, with a known load its mass."""
    heavy = tmp_path / "heavy.yaml"
    heavy.write_text(PLANT.read_text()
                     + "bodies:\n  palm: {mass_kg: 0.2, com_m: [0.001, -0.0008, 0.018]}\n")
    true = load_wrist_config(None, (heavy,))
    sets = [synthetic_dwells(true, _grid()),
            synthetic_dwells(true, _grid(), load=(0.3, (0.0, 0.0, 0.015)), source="loaded"),
            synthetic_dwells(true, _grid(), gravity_m_s2=(0.0, -9.81, 0.0),
                             source="horizontal")]
    result = fit(sets, load_wrist_config(), options=FitOptions(min_dwells=8))
    assert not result.unidentifiable
    assert result.value("palm.mass") == pytest.approx(0.2, rel=1e-4)
    for name, true_m in (("palm.com_x", 0.001), ("palm.com_y", -0.0008), ("palm.com_z", 0.018)):
        assert result.value(name) == pytest.approx(true_m, abs=1e-7), name


# ------------------------------------------------------- the fit's model and Jacobian
def _three_mounts(true) -> list[Dwells]:
    return [synthetic_dwells(true, _grid()),
            synthetic_dwells(true, _grid(), load=(0.3, (0.0, 0.0, 0.015)), source="loaded"),
            synthetic_dwells(true, _grid(), gravity_m_s2=(0.0, -9.81, 0.0),
                             source="horizontal")]


def _pose_model(recordings: list[Dwells]):
    from wristctl.calibration.parameters import catalogue
    from wristctl.calibration.pose_model import PoseModel

    base = load_wrist_config()
    params = catalogue(base, node_offsets=True)
    return PoseModel(base, params, recordings, FitOptions(min_dwells=8)), params


def test_the_patched_model_arrays_are_those_of_the_parsed_configuration() -> None:
    """Every parameter (node offsets and a hung load included) reaches the statics and
    the actuation map exactly as parsing the overlaid configuration does."""
    from wristctl.config.wrist import mounted

    model, params = _pose_model(_three_mounts(load_wrist_config(None, (PLANT,))))
    rng = np.random.default_rng(5)
    for _ in range(3):
        x = np.array([p.nominal + rng.uniform(-0.5, 0.5) * p.scale for p in params])
        arrays = model._arrays(x)
        config = model.config(x)
        amap = ActuationMap.from_config(config)
        for name in ("neutral", "matrix", "zero"):
            assert np.array_equal(getattr(arrays.actuation, name), getattr(amap, name))
        for load in (None, (0.3, (0.0, 0.0, 0.015))):
            want = WristModel(mounted(config, load=load)).geometry
            got = model._geometry(arrays, load)
            for name in ("stiffness", "rest_length", "end_local", "mass", "com_local"):
                assert np.array_equal(getattr(got, name), getattr(want, name)), name


def test_a_value_the_configuration_refuses_is_refused_by_the_fit_too() -> None:
    from wristctl.errors import ConfigError

    model, params = _pose_model([synthetic_dwells(load_wrist_config(), _grid())])
    x = np.array([p.nominal for p in params])
    x[[p.name for p in params].index("springs.stiffness")] = -1.0
    assert model._arrays(x) is None
    with pytest.raises(ConfigError, match="must be > 0"):
        model.predict(x)


def test_the_jacobian_through_the_equilibria_matches_central_differences() -> None:
    """dx*/dp = −H⁻¹ ∂g/∂p per dwell, against central differences of the solved
    residual, for every kind of parameter, with a hung load and a horizontal mount,
    away from the configured values (so that the orientation error is not small)."""
    model, params = _pose_model(_three_mounts(load_wrist_config(None, (PLANT,))))
    scale = np.array([p.scale for p in params])
    x = np.array([p.nominal for p in params]) + 0.3 * scale * np.sin(np.arange(len(params)))
    J = model.jacobian(x, range(len(params)), scale)
    step = 1e-3
    for j, p in enumerate(params):
        e = np.zeros(len(params))
        e[j] = step * scale[j]
        want = (model.residual(x + e) - model.residual(x - e)) / (2.0 * step)
        err = np.linalg.norm(J[:, j] - want) / np.linalg.norm(want)
        assert err < 1e-4, (p.name, err)
