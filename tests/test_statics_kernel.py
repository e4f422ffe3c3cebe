"""The compiled statics kernel against the numpy reference on the same seeded cases.

Agreement: poses to 1e-12 m and 1e-10 rad, the same iteration counts, stability,
slack sets and active contacts, the same exceptions; energy, gradient and Hessian
equal at random poses (with and without active contacts) and the kernel's gradient
equal to finite differences of its own energy.  The kernel compiles (or loads from
numba's cache) once per test run: the module-scoped models share one process.
"""

from __future__ import annotations

import copy
import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from wristctl.config import Where
from wristctl.config.wrist import parse_wrist_config
from wristctl.errors import EquilibriumError
from wristctl.statics import WristModel, backend, kernel_cache
from wristctl.statics.energy import evaluate
from wristctl.statics.rotations import matrix_from_rotation_vector
from wristctl.statics.solver import SolverOptions, solve_equilibrium

pytest.importorskip("numba")
from wristctl.statics import kernel

MM = 1e-3


def _contact_config(model: WristModel) -> object:
    """The default mechanism with plate and carpal shapes whose contacts close early."""
    doc = copy.deepcopy(dict(model.config.raw))
    plate = {"width_m": 0.05, "thickness_m": 0.03, "node_inset_m": 0.012}
    doc["contact"] = {
        "stiffness_N_per_m": 1e5, "section": "round", "rim_points": 12,
        "plates": {"forearm": {**plate, "facing": 1}, "palm": {**plate, "facing": -1}},
        "carpal": {"body": "carpal", "width_m": 0.02, "height_m": 0.06},
    }
    return parse_wrist_config(doc, Where("<test contact>"))


@pytest.fixture(scope="module")
def pairs() -> dict[str, tuple[WristModel, WristModel]]:
    """(kernel model, numpy model) for the default mechanism and one with contacts."""
    plain = WristModel.from_config()
    assert isinstance(plain._solve, backend.KernelSolver)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(backend.ENV_VAR, "numpy")
        plain_np = WristModel.from_config()
        contact_np = WristModel.from_wrist_config(_contact_config(plain))
    assert plain_np._solve is solve_equilibrium
    contact = WristModel.from_wrist_config(_contact_config(plain))
    return {"plain": (plain, plain_np), "contact": (contact, contact_np)}


def _rotation_angle(R1: np.ndarray, R2: np.ndarray) -> float:
    """Largest angle [rad] between corresponding body rotations."""
    worst = 0.0
    for a, b in zip(R1, R2, strict=True):
        D = a.T @ b
        c = (np.trace(D) - 1.0) / 2.0
        # arccos is ill-conditioned at 1: the skew part's norm is sin θ.
        s = np.linalg.norm((D - D.T)[[2, 0, 1], [1, 2, 0]]) / 2.0
        worst = max(worst, math.atan2(s, c))
    return worst


def _assert_same(k, n) -> None:
    assert np.abs(k.positions - n.positions).max() <= 1e-12
    assert _rotation_angle(k.rotations, n.rotations) <= 1e-10
    assert k.iterations == n.iterations
    assert k.stable == n.stable
    assert np.array_equal(k.slack, n.slack)
    assert k.active_contacts == n.active_contacts
    assert k.residual_force_N <= 1e-9 and k.residual_moment_Nm <= 1e-10
    assert np.allclose(k.palm_stiffness_matrix, n.palm_stiffness_matrix,
                       rtol=1e-8, atol=1e-8 * np.abs(n.palm_stiffness_matrix).max())


def _case(rng: np.random.Generator, loaded: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rest lengths in the working range, gravity of any direction, a palm wrench."""
    rest = rng.uniform(8.0, 36.0, 4) * MM
    d = rng.normal(size=3)
    gravity = 9.81 * d / np.linalg.norm(d)
    wrench = (np.concatenate([rng.uniform(-1, 1, 3), rng.uniform(-0.01, 0.01, 3)])
              if loaded else np.zeros(6))
    return rest, gravity, wrench


@pytest.mark.parametrize("name", ["plain", "contact"])
@pytest.mark.parametrize("seed", range(6))
def test_cold_and_warm_solves_agree_with_the_reference(pairs, name, seed) -> None:
    km, nm = pairs[name]
    rng = np.random.default_rng(100 + seed)
    rest, gravity, wrench = _case(rng, loaded=seed % 2 == 1)
    if name == "contact" and seed < 3:
        # Tilts that rest the palm on the forearm (as test_statics' contact case).
        rest = np.array([0.0, 30.0, 60.0, 30.0]) * MM + rng.uniform(-2, 2, 4) * MM
        rest[0] = 0.0
    try:
        n_cold = nm.equilibrium(rest, gravity, wrench)
    except EquilibriumError as exc:
        message = str(exc)
        n_cold = None
    if n_cold is None:
        with pytest.raises(EquilibriumError) as k_exc:
            km.equilibrium(rest, gravity, wrench)
        assert str(k_exc.value) == message
        return
    k_cold = km.equilibrium(rest, gravity, wrench)
    _assert_same(k_cold, n_cold)
    # Warm: one control tick away, from each path's own previous solution.
    step = rng.uniform(-0.05, 0.05, 4) * MM
    rest2 = np.maximum(rest + step, 0.0)
    _assert_same(km.equilibrium(rest2, gravity, wrench, start=k_cold),
                 nm.equilibrium(rest2, gravity, wrench, start=n_cold))


@pytest.mark.parametrize("name", ["plain", "contact"])
def test_the_lazy_final_hessian_is_the_hessian_of_the_final_state(pairs, name) -> None:
    # A warm solve leaves its final Hessian to the first access (kernel.final_hessian);
    # it must be the same numbers as the Hessian of the returned state computed directly.
    km, _ = pairs[name]
    rest = np.array([0.0, 30.0, 60.0, 30.0]) * MM if name == "contact" else None
    cold = km.equilibrium(rest)
    warm = km.equilibrium(None if rest is None else rest + 0.02 * MM, start=cold)
    ev = warm._sol.evaluation
    assert isinstance(ev, backend.KernelEvaluation) and not ev._has_H
    ks = km._solve
    _, _, H = kernel.evaluate_with_hessian(
        ks.arrays, ks.palm, ks.kc, warm.positions, warm.rotations, warm.rest_length_all,
        warm.gravity, warm.wrench[:3].copy(), warm.wrench[3:].copy())
    np.testing.assert_allclose(warm.hessian, H, rtol=1e-12, atol=1e-12 * np.abs(H).max())
    assert ev._has_H and warm.hessian is not H  # filled in the result buffer, once
    assert warm.stable


def test_the_contact_cases_do_press_on_contacts(pairs) -> None:
    # Guards the agreement test above against contact cases that never touch.
    km, _ = pairs["contact"]
    eq = km.equilibrium(np.array([0.0, 30.0, 60.0, 30.0]) * MM)
    assert "palm-forearm" in eq.active_contacts


@pytest.mark.parametrize("name", ["plain", "contact"])
@pytest.mark.parametrize("seed", range(3))
def test_energy_gradient_and_hessian_equal_the_reference(pairs, name, seed) -> None:
    km, _ = pairs[name]
    geom = km.geometry
    rng = np.random.default_rng(seed)
    eq = km.equilibrium(np.array([0.0, 30.0, 60.0, 30.0]) * MM if name == "contact"
                        else km.neutral_rest_lengths + rng.uniform(-3, 3, 4) * MM)
    positions = eq.positions + rng.uniform(-0.5, 0.5, (2, 3)) * MM
    # 2 mm presses at least two contact points at every seed on the default mechanism
    # (the identified model of issue 12 sits higher on its springs than 1 mm reaches).
    positions[geom.palm, 2] -= (2.0 if name == "contact" else 1.0) * MM
    rotations = matrix_from_rotation_vector(rng.uniform(-0.05, 0.05, (2, 3))) @ eq.rotations
    rest = eq.rest_length_all
    gravity = rng.normal(size=3) * 5.0
    force, torque = rng.normal(size=3), rng.normal(size=3) * 0.01
    ref = evaluate(geom, positions, rotations, rest, gravity, force, torque)
    if name == "contact":
        assert (ref.contact_forces > 0).sum() >= 2, "the pose must press on contacts"
    ks = km._solve
    energy, grad, H = kernel.evaluate_with_hessian(
        ks.arrays, ks.palm, ks.kc, positions, rotations, rest, gravity, force, torque)
    assert energy == pytest.approx(ref.energy, rel=1e-13, abs=1e-15)
    assert np.abs(grad - ref.gradient).max() <= 1e-12 * np.abs(ref.gradient).max()
    assert np.abs(H - ref.hessian).max() <= 1e-12 * np.abs(ref.hessian).max()

    # Finite differences of the kernel's own energy (the torque's work −τ·φ_palm).
    def V(q: np.ndarray) -> float:
        r, R = kernel._apply(positions, rotations, q)
        e = kernel.evaluate_with_hessian(ks.arrays, ks.palm, ks.kc, r, R, rest, gravity,
                                         force, torque)[0]
        return e - float(torque @ q[6 * geom.palm + 3:6 * geom.palm + 6])

    h = 1e-7
    g_fd = np.array([(V(h * e) - V(-h * e)) / (2 * h) for e in np.eye(12)])
    assert np.linalg.norm(g_fd - grad) <= 1e-5 * np.linalg.norm(grad)


def test_solver_failures_raise_the_reference_exceptions(pairs) -> None:
    km, _ = pairs["plain"]
    geom = km.geometry
    rest = geom.rest_length.copy()
    rest[geom.tendons] = np.array([24.0, 30.0, 36.0, 30.0]) * MM
    args = (geom, rest, km.default_gravity, np.zeros(3), np.zeros(3),
            km._assembly_positions, km._assembly_rotations)
    too_few = SolverOptions(max_iterations=1)
    with pytest.raises(EquilibriumError) as ref:
        solve_equilibrium(*args, too_few)
    with pytest.raises(EquilibriumError) as got:
        km._solve(*args, too_few)
    assert str(got.value) == str(ref.value)
    assert "no equilibrium after 1 iterations" in str(got.value)
    bad = np.full((2, 3), np.nan)
    with pytest.raises(EquilibriumError, match="non-finite residual after 0 iterations"):
        km._solve(geom, rest, km.default_gravity, np.zeros(3), np.zeros(3), bad,
                  km._assembly_rotations, km.options)
    with pytest.raises(ValueError, match=r"rest_length must have shape \(20,\)"):
        km._solve(geom, rest[:4], *args[2:], km.options)


def test_numpy_is_selected_by_the_environment_and_bad_values_are_refused(monkeypatch) -> None:
    monkeypatch.setenv(backend.ENV_VAR, "numpy")
    assert backend.backend_name() == "numpy"
    monkeypatch.setenv(backend.ENV_VAR, "fortran")
    with pytest.raises(ValueError, match="WRISTCTL_STATICS must be one of"):
        backend.backend_name()


def test_without_numba_the_numpy_path_is_used_and_said_once(monkeypatch, capsys) -> None:
    monkeypatch.delenv(backend.ENV_VAR, raising=False)
    monkeypatch.setitem(sys.modules, "wristctl.statics.kernel", None)  # import fails
    monkeypatch.setattr(backend, "_warned", False)
    assert backend.backend_name() == "numpy"
    assert backend.backend_name() == "numpy"
    err = capsys.readouterr().err
    assert err.count("numba is not available") == 1


# -- batched solves and the calibration fit's batch --------------------------------


def test_batched_solves_equal_one_solve_each(pairs) -> None:
    for name in ("plain", "contact"):
        km, _ = pairs[name]
        ks, geom = km._solve, km.geometry
        rng = np.random.default_rng(11)
        tendon = km.neutral_rest_lengths + rng.uniform(-4, 4, (7, 4)) * MM
        rest = np.repeat(geom.rest_length[None, :], 7, axis=0)
        rest[:, geom.tendons] = tendon
        starts = np.repeat(km._assembly_start[None, :], 7, axis=0)
        status, iterations, has_hint, bufs = ks.solve_many(
            rest, km.default_gravity, starts, np.zeros(7, dtype=bool), km.options, True)
        assert (status == 0).all()
        for i in range(7):
            one = km.equilibrium(tendon[i])
            # The same Newton steps; their last bits may differ between the two
            # compiled entry points (each vectorised on its own), not their meaning.
            np.testing.assert_allclose(ks.view(bufs, "positions")[i], one.positions,
                                       rtol=0.0, atol=1e-12)  # [m]
            np.testing.assert_allclose(ks.view(bufs, "rotations")[i], one.rotations,
                                       rtol=0.0, atol=1e-12)  # rotation-matrix entries
            assert iterations[i] == one.iterations
        # Warm from the batch's own buffers, as the fit does.
        tendon2 = tendon + rng.uniform(-0.05, 0.05, (7, 4)) * MM
        rest[:, geom.tendons] = tendon2
        status, _, _, bufs2 = ks.solve_many(rest, km.default_gravity, bufs, has_hint,
                                            km.options, False)
        assert (status == 0).all()
        for i in range(7):
            start = km.equilibrium(tendon[i])
            one = km.equilibrium(tendon2[i], start=start)
            np.testing.assert_allclose(ks.view(bufs2, "positions")[i], one.positions,
                                       rtol=0.0, atol=1e-12)  # [m]


def test_quaternions_from_matrices_equal_the_scalar_conversion() -> None:
    from wristctl.statics.rotations import quaternion_from_matrix, quaternions_from_matrices

    rng = np.random.default_rng(5)
    vecs = rng.normal(size=(400, 3)) * rng.uniform(0, math.pi, (400, 1))
    vecs[:4] = [[math.pi, 0, 0], [0, math.pi, 0], [0, 0, math.pi], [0, 0, 0]]
    Rs = matrix_from_rotation_vector(vecs)
    got = quaternions_from_matrices(Rs)
    want = np.array([quaternion_from_matrix(R) for R in Rs])
    assert np.abs(got - want).max() <= 1e-15


def test_the_fit_batch_predicts_the_per_dwell_poses_and_fits_the_same() -> None:
    """The calibration fit's batch (one kernel call per recording) against its
    one-``equilibrium``-per-dwell path: poses to 1e-12 m / 1e-10 in the quaternion over
    a cold and a warm evaluation, and the same fitted parameters (relative 1e-6 of
    each parameter's scale; the least-squares path only sees rounding differences)."""
    from wristctl.calibration import fit as fit_module
    from wristctl.calibration.parameters import catalogue, select
    from wristctl.config.wrist import load_wrist_config
    from wristctl.paths import default_config_dir
    from wristctl.testing.dwells import synthetic_dwells

    base = load_wrist_config()
    plant = load_wrist_config(None, (default_config_dir() / "plants" / "perturbed.yaml",))
    unit = np.linspace(-1.0, 1.0, 3)
    motors = np.array([[a * 0.6, b * 0.6, d] for d in (-0.002, 0.004) for a in unit
                       for b in unit])
    data = synthetic_dwells(plant, motors, source="grid 3x3x2")
    names = ["M1.gain", "M2.gain", "M3.gain", "springs.stiffness"]
    params = select(catalogue(base), names)
    x0 = np.array([p.nominal for p in params])
    opts = fit_module.FitOptions(min_dwells=8)

    class PerDwell(fit_module.PoseModel):
        def _predict_batch(self, k, rec, model, amap, values):
            return self._predict_dwells(k, rec, model, amap, values)

    batch = fit_module.PoseModel(base, params, [data], opts)
    single = PerDwell(base, params, [data], opts)
    for x in (x0, x0 * (1.0 + 1e-3 * np.arange(1, len(x0) + 1))):
        pb, qb = batch.predict(x)
        ps, qs = single.predict(x)
        assert np.abs(pb - ps).max() <= 1e-12
        assert np.abs(qb - qs).max() <= 1e-10
    new = fit_module.fit([data], base, options=opts, names=names)
    saved = fit_module.PoseModel
    fit_module.PoseModel = PerDwell
    try:
        old = fit_module.fit([data], base, options=opts, names=names)
    finally:
        fit_module.PoseModel = saved
    for a, b, p in zip(new.parameters, old.parameters, params, strict=True):
        assert a.status == b.status
        assert abs(a.value - b.value) <= 1e-6 * p.scale


def _load_cached_module(path: Path, name: str) -> Any:
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_cold_kernel_cache_is_numbas_own_verdict(tmp_path: Path) -> None:
    """Cold until numba has compiled an entry point for this machine and this source;
    warm after, also when the source file is rewritten unchanged (a reinstall, a
    checkout: numba stamps its index with the source's digest, not its time), cold again
    when the source changes.  A real cached numba function stands in for the kernel."""
    from types import SimpleNamespace

    source = tmp_path / "tiny_kernel.py"
    text = "from numba import njit\n\n\n@njit(cache=True)\ndef f(x):\n    return x + 1.0\n"
    source.write_text(text)

    def as_kernel(module: Any) -> SimpleNamespace:
        return SimpleNamespace(__file__=str(source),
                               **{n: module.f for n in kernel_cache.ENTRY_POINTS})

    module = _load_cached_module(source, "tiny_kernel_a")
    cold, folder = kernel_cache.kernel_cache_is_cold(as_kernel(module))
    assert cold and folder  # beside the source, or under NUMBA_CACHE_DIR when set
    assert module.f(1.0) == 2.0  # compiles and writes the cache
    assert Path(folder).is_dir()
    assert kernel_cache.kernel_cache_is_cold(as_kernel(module)) == (False, folder)
    later = source.stat().st_mtime + 100
    source.write_text(text)
    os.utime(source, (later, later))
    again = _load_cached_module(source, "tiny_kernel_b")
    assert kernel_cache.kernel_cache_is_cold(as_kernel(again)) == (False, folder)
    source.write_text(text.replace("1.0", "2.0"))
    changed = _load_cached_module(source, "tiny_kernel_c")
    assert kernel_cache.kernel_cache_is_cold(as_kernel(changed))[0]
    no_cache = SimpleNamespace(__file__=str(source),
                               **{n: SimpleNamespace() for n in kernel_cache.ENTRY_POINTS})
    assert kernel_cache.kernel_cache_is_cold(no_cache) == (False, "")


def test_an_overload_for_another_machine_or_bytecode_is_not_cached() -> None:
    """numba keys an overload by (signature, code generator, (bytecode digest, closure
    digest)): only this machine's code generator and this bytecode count."""
    import hashlib

    def f(x: float) -> float:
        return x + 1.0

    code = hashlib.sha256(f.__code__.co_code).hexdigest()
    here = ("x86_64-unknown-linux-gnu", "znver5", "+avx2")
    generic = ("x86_64-unknown-linux-gnu", "generic", "")
    entry = ("(float64,)", here, (code, "closure"))
    assert kernel_cache.overload_is_cached({entry: "f.1.nbc"}, here, f)
    assert not kernel_cache.overload_is_cached({entry: "f.1.nbc"}, generic, f)
    assert not kernel_cache.overload_is_cached({("(float64,)", here, ("0" * 64, "")): "x"}, here, f)
    assert not kernel_cache.overload_is_cached({}, here, f)


def test_the_kernel_imports_without_scipy_linalg_or_cffi() -> None:
    """numba's BLAS and cffi probes are refused at the kernel's import (0.3-0.4 s of
    every start): numba's CPU target loads its registries (what the first cached
    function's load does) without importing ``scipy.linalg`` or ``cffi``, and a later
    import of either works as usual.  In a fresh interpreter (the probes run once)."""
    probe = (
        "import importlib.util, sys, json\n"
        "from wristctl.statics import backend\n"
        "backend.import_kernel()\n"
        "from numba.core.registry import cpu_target\n"
        "cpu_target.target_context.refresh()\n"
        "before = [m for m in ('scipy.linalg', 'cffi') if m in sys.modules]\n"
        "import scipy.linalg\n"
        "ffi = None\n"
        "if importlib.util.find_spec('cffi') is not None:  # optional: not a dependency\n"
        "    import cffi\n"
        "    ffi = cffi.FFI().sizeof('int')\n"
        "print(json.dumps({'before': before, 'ffi': ffi,\n"
        "                  'lu': scipy.linalg.lu_factor([[2.0]])[0].tolist()}))\n")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True, timeout=120)
    doc = json.loads(out.stdout.strip().splitlines()[-1])
    assert doc["before"] == [] and doc["lu"] == [[2.0]]
    assert doc["ffi"] in (None, 4)
