"""The residual tilt correction: its fit, its aim, its YAML section and its hook.

Pure parts on synthetic residuals (no statics); the fit's integration on the virtual
wrist is in tests/test_calibration_fit.py and tests/test_prototype_calibration.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from wristctl.calibration.correction import fit_tilt_correction, polynomial_terms
from wristctl.config.tilt_correction import TiltCorrection, aimed
from wristctl.config.wrist import load_wrist_config
from wristctl.errors import CalibrationError, ConfigError

LEVELS_N_PER_M = (150.0, 450.0, 1400.0)


def _sweep_points(n: int = 7, amplitude: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Model tilts [rad] of a grid at three stiffness levels, and their stiffness [N/m]."""
    unit = np.linspace(-1.0, 1.0, n)
    tilt = np.array([[a * amplitude, b * amplitude] for _ in LEVELS_N_PER_M
                     for a in unit for b in unit])
    k = np.repeat(LEVELS_N_PER_M, n * n)
    return tilt, k


def _smooth(tilt: np.ndarray, k: np.ndarray) -> np.ndarray:
    """A known smooth residual [rad]: quadratic in the tilt, linear in log stiffness,
    about 0.3 deg at the grid's edge (the size of the prototype's)."""
    w = np.log(k / 450.0)
    x, y = tilt[:, 0], tilt[:, 1]
    cx = 2e-3 * x + 8e-3 * x * y - 1e-3 * w * x + 2e-4
    cy = -4e-3 * y + 6e-3 * x * x + 5e-4 * w
    return np.column_stack([cx, cy])


def test_a_known_smooth_residual_is_recovered_within_its_noise() -> None:
    tilt, k = _sweep_points()
    sigma = 1e-4  # rad per axis, as the friction band's scatter about a smooth map
    rng = np.random.default_rng(7)
    noisy = _smooth(tilt, k) + rng.normal(scale=sigma, size=tilt.shape)
    fitted = fit_tilt_correction(tilt, k, noisy)
    c = fitted.correction
    assert c is not None and c.stiffness_domain_N_per_m is not None
    n = tilt.shape[0]
    # A linear smoother of p terms predicts with a standard error of about
    # sigma * sqrt(p / n) per axis at the data; held-out interior points (between the
    # grid's nodes and levels) get the same order: five of those is the bound.
    tol = 5.0 * sigma * math.sqrt(len(c.terms) / n)
    rng2 = np.random.default_rng(8)
    probe = rng2.uniform(-0.45, 0.45, size=(200, 2))
    pk = np.exp(rng2.uniform(math.log(160.0), math.log(1300.0), size=200))
    err = np.abs(c.evaluate(probe, pk) - _smooth(probe, pk))
    assert err.max() < tol
    # The cross-validated residual is the noise (two axes), not the signal.
    assert sigma * math.sqrt(2) * 0.8 < c.cv_rms_rad < sigma * math.sqrt(2) * 1.3
    assert c.residual_rms_rad > 10 * c.cv_rms_rad


def test_a_zero_residual_gives_no_correction() -> None:
    tilt, k = _sweep_points(5)
    fitted = fit_tilt_correction(tilt, k, np.zeros_like(tilt))
    assert fitted.correction is None
    assert fitted.residual_rms_rad == 0.0
    assert "none" in fitted.describe()
    # Every candidate's own coefficients are zero too: it cross-validates to 0.
    assert all(c.cv_rms_rad == 0.0 for c in fitted.candidates if c.cv_rms_rad is not None)


def test_pure_noise_is_not_fitted_as_a_correction_larger_than_the_noise() -> None:
    tilt, k = _sweep_points(5)
    sigma = 2e-4
    r = np.random.default_rng(3).normal(scale=sigma, size=tilt.shape)
    fitted = fit_tilt_correction(tilt, k, r)
    if fitted.correction is not None:  # CV may keep a few heavily smoothed terms
        assert fitted.largest_rad < 3.0 * sigma


def test_one_stiffness_level_gives_a_tilt_only_correction() -> None:
    tilt, _ = _sweep_points(5)
    k = np.full(tilt.shape[0], 300.0)
    fitted = fit_tilt_correction(tilt, k, _smooth(tilt, k))
    c = fitted.correction
    assert c is not None and c.stiffness_domain_N_per_m is None
    assert c.stiffness_degree == 0


@pytest.mark.parametrize(("args", "match"), [
    ((np.zeros((4, 3)), np.ones(4), np.zeros((4, 2))), "expected"),
    ((np.zeros((1, 2)), np.ones(1), np.zeros((1, 2))), "at least 2"),
    ((np.zeros((4, 2)), np.ones(4), np.zeros((4, 2))), "does not vary"),
    ((np.full((4, 2), np.nan), np.ones(4), np.zeros((4, 2))), "finite"),
])
def test_bad_fit_inputs_are_refused(args, match) -> None:
    with pytest.raises(ValueError, match=match):
        fit_tilt_correction(*args)


def _correction(scale: float = 1.0) -> TiltCorrection:
    """A correction with tilt and stiffness terms, about 0.3 deg at scale 1."""
    tilt, k = _sweep_points(5)
    fitted = fit_tilt_correction(tilt, k, scale * _smooth(tilt, k))
    assert fitted.correction is not None
    return fitted.correction


def test_the_aim_is_a_fixed_point_and_lands_on_the_target() -> None:
    c = _correction()
    for target in ([0.3, -0.2], [0.0, 0.0], [-0.45, 0.4]):
        a = c.aim(target[0], target[1], 300.0)
        landed = a + c(float(a[0]), float(a[1]), 300.0)
        assert np.abs(landed - target).max() < 1e-10
        assert np.abs(a - target).max() > 1e-5  # it did move the aim
        # From another start (the loop starts from the last tick's correction): the
        # same fixed point, to the tolerance.
        b = c.aim(target[0], target[1], 300.0, start=(target[0] + 0.01, target[1] - 0.01))
        assert np.abs(b - a).max() < 1e-9


def test_one_point_evaluation_is_the_vectorised_one() -> None:
    c = _correction()
    rng = np.random.default_rng(4)
    t = rng.uniform(-0.7, 0.7, size=(50, 2))  # inside and outside the domain
    k = np.exp(rng.uniform(math.log(100.0), math.log(3000.0), size=50))
    one = np.array([c.at(float(a), float(b), float(kk)) for (a, b), kk in zip(t, k, strict=True)])
    # Sums of the same terms in another order: equal to rounding of a 0.3 deg sum.
    assert np.allclose(one, c.evaluate(t, k), rtol=0.0, atol=1e-15)


def test_an_aim_that_cannot_contract_is_an_error() -> None:
    # A "correction" of slope 4 about x: a ← t − c(a) swings between the domain's
    # clamped ends instead of settling.
    steep = TiltCorrection(((1, 0, 0),), np.array([[2.0, 0.0]]), (-0.5, 0.5), (-0.5, 0.5),
                           None, 0.0, 10, 0.1, 0.1, max_correction_rad=10.0)
    with pytest.raises(CalibrationError, match="did not converge"):
        steep.aim(0.2, 0.0, 300.0)


def test_outside_its_domain_the_correction_is_held_at_the_boundary_and_capped() -> None:
    c = _correction()
    x1, (y0, y1) = c.tilt_x_domain_rad[1], c.tilt_y_domain_rad
    k0, k1 = c.stiffness_domain_N_per_m
    inside = c.evaluate([[x1, y0]], [k1])
    outside = c.evaluate([[x1 + 0.3, y0 - 0.2]], [k1 * 5.0])
    assert np.allclose(inside, outside, rtol=0.0, atol=1e-15)
    capped = TiltCorrection(c.terms, 100.0 * c.coefficients_rad, c.tilt_x_domain_rad,
                            c.tilt_y_domain_rad, (k0, k1), c.smoothing, c.dwells,
                            c.residual_rms_rad, c.cv_rms_rad, max_correction_rad=1e-3)
    size = np.linalg.norm(capped.evaluate([[x1, y1], [0.1, 0.0]], [k0, 500.0]), axis=1)
    assert size.max() <= 1e-3 * (1 + 1e-12)


def test_aimed_composes_the_task_map_and_is_the_identity_without_a_correction() -> None:
    def to_motors(x: np.ndarray) -> np.ndarray:
        return np.array([10.0 * x[0], -3.0 * x[1], 1e-3 * x[2]])

    assert aimed(to_motors, None) is to_motors
    c = _correction()
    m = aimed(to_motors, c)(np.array([0.2, 0.1, 300.0]))
    a = c.aim(0.2, 0.1, 300.0)
    assert np.allclose(m, to_motors(np.array([a[0], a[1], 300.0])), rtol=1e-12, atol=0.0)


def _write(tmp_path, name: str, doc: dict):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
    return path


def test_the_section_round_trips_through_a_calibration_overlay(tmp_path) -> None:
    c = _correction()
    zero = {"transmission": {"corrections": {"M1": {"zero_offset_rad": 0.01}}}}
    path = _write(tmp_path, "cal.yaml", {**zero, "tilt_correction": c.to_yaml()})
    cfg = load_wrist_config(None, (path,))
    back = cfg.tilt_correction
    assert back is not None and back.terms == c.terms
    assert cfg.transmission.zero_offsets["M1"] == pytest.approx(0.01, abs=1e-15)
    probe = np.array([[0.1, -0.3], [0.45, 0.2]])
    # YAML keeps a float's shortest repr: the same doubles, so the same values to
    # rounding of the polynomial's sum.
    assert np.allclose(back.evaluate(probe, [200.0, 900.0]), c.evaluate(probe, [200.0, 900.0]),
                       rtol=0.0, atol=1e-15)
    # Nominal: no section, no correction; the statics' document is unchanged by it.
    assert load_wrist_config().tilt_correction is None
    assert {k: v for k, v in cfg.raw.items() if k != "tilt_correction"} == \
        load_wrist_config(None, (_write(tmp_path, "zero.yaml", zero),)).raw


def test_a_later_overlay_replaces_the_section_whole(tmp_path) -> None:
    first = _correction().to_yaml()
    tilt, _ = _sweep_points(5)
    second_fit = fit_tilt_correction(tilt, np.full(tilt.shape[0], 300.0),
                                     _smooth(tilt, np.full(tilt.shape[0], 300.0)))
    second = second_fit.correction.to_yaml()
    assert "stiffness_N_per_m" in first["domain"]
    assert "stiffness_N_per_m" not in second["domain"]
    a = _write(tmp_path, "a.yaml", {"tilt_correction": first})
    b = _write(tmp_path, "b.yaml", {"tilt_correction": second})
    other = _write(tmp_path, "o.yaml", {"transmission": {"corrections": {"M2": {"gain": 1.01}}}})
    cfg = load_wrist_config(None, (a, b))
    assert cfg.tilt_correction.to_yaml() == second
    # An overlay without the section keeps the one before.
    assert load_wrist_config(None, (a, other)).tilt_correction.to_yaml() == first


def _section() -> dict:
    return _correction().to_yaml()


def _bad(edit):
    doc = _section()
    edit(doc)
    return doc


@pytest.mark.parametrize(("edit", "key", "words"), [
    (lambda d: d.pop("terms"), "tilt_correction", "missing required key(s) ['terms']"),
    (lambda d: d.update(spline=1), "tilt_correction.spline", "unknown key"),
    (lambda d: d.update(model="spline"), "tilt_correction.model", "choose one of ['polynomial']"),
    (lambda d: d["domain"].update(tilt_x_rad=[0.2, 0.1]), "tilt_correction.domain.tilt_x_rad",
     "low must be below high"),
    (lambda d: d["domain"].update(tilt_y_rad=[0.1]), "tilt_correction.domain.tilt_y_rad",
     "expected [low, high]"),
    (lambda d: d["domain"].pop("stiffness_N_per_m"), "tilt_correction.terms",
     "needs domain.stiffness_N_per_m"),
    (lambda d: d["terms"].append([0, 0, 0]), "tilt_correction.terms", "repeats term 0"),
    (lambda d: d["terms"].__setitem__(1, [1, -1, 0]), "tilt_correction.terms[1][1]", ">= 0"),
    (lambda d: d["coefficients_rad"].pop(), "tilt_correction.coefficients_rad",
     "one [x, y] pair per term"),
    (lambda d: d["coefficients_rad"].__setitem__(0, [0.0]), "tilt_correction.coefficients_rad[0]",
     "expected [x, y]"),
    (lambda d: d.update(cv_rms_rad="small"), "tilt_correction.cv_rms_rad", "expected a number"),
    (lambda d: d.update(max_correction_rad=1.0), "tilt_correction.max_correction_rad", "<= 0.1"),
])
def test_a_malformed_section_names_its_key_and_what_is_allowed(edit, key, words,
                                                                  tmp_path) -> None:
    path = _write(tmp_path, "cal.yaml", {"tilt_correction": _bad(edit)})
    with pytest.raises(ConfigError) as info:
        load_wrist_config(None, (path,))
    text = str(info.value)
    assert key in text and words in text and "cal.yaml" in text


def test_what_to_yaml_writes_loads_back_as_written(tmp_path) -> None:
    c = _correction()
    back = load_wrist_config(None, (_write(tmp_path, "c.yaml", {"tilt_correction": c.to_yaml()}),))
    assert back.tilt_correction.to_yaml() == c.to_yaml()
    assert polynomial_terms(1, 1) == ((0, 0, 0), (1, 0, 0), (0, 1, 0),
                                      (0, 0, 1), (1, 0, 1), (0, 1, 1))
