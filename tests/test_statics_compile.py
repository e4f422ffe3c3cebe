"""The first command on a machine whose numba cache is cold: it solves on the numpy
reference while one background process compiles the kernel (statics/backend.py,
``WRISTCTL_KERNEL_COMPILE``), says so on its first line, and two commands starting at
once start one compile.  Each case runs in a fresh interpreter with its own empty
``NUMBA_CACHE_DIR`` (numba reads it at import).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from wristctl.schema import validate_summary
from wristctl.statics import backend

#: A command's model-building step, with the compile lock already held by someone else
#: when ``hold`` is given (as a second command starting meanwhile sees it).
PROBE = r"""
import fcntl, json, os, sys
from wristctl.statics import backend, kernel
from wristctl.statics.solver import solve_equilibrium
cold, folder = backend.kernel_cache_is_cold(kernel)
held = None
if sys.argv[1] == "hold":
    os.makedirs(folder, exist_ok=True)
    held = open(os.path.join(folder, backend.COMPILE_LOCK), "w")
    fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
from wristctl.statics import WristModel
model = WristModel.from_config()
print(json.dumps({"cold": cold, "folder": folder, "numpy": model._solve is solve_equilibrium,
                  "in_use": backend.backend_in_use()}))
"""


def _probe(tmp_path: Path, mode: str | None, hold: bool,
           statics: str | None = None) -> tuple[dict, str]:
    env = {k: v for k, v in os.environ.items()
           if k not in (backend.ENV_VAR, backend.COMPILE_ENV_VAR)}
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba")
    if mode is not None:
        env[backend.COMPILE_ENV_VAR] = mode
    if statics is not None:
        env[backend.ENV_VAR] = statics
    out = subprocess.run([sys.executable, "-c", PROBE, "hold" if hold else "free"], env=env,
                         capture_output=True, text=True, check=True, timeout=600)
    return json.loads(out.stdout.strip().splitlines()[-1]), out.stderr


def test_a_compile_in_progress_elsewhere_leaves_this_command_on_numpy(tmp_path: Path) -> None:
    doc, err = _probe(tmp_path, "background", hold=True)
    assert doc["cold"] and doc["numpy"] and doc["in_use"] == "numpy"
    first = err.splitlines()[0]
    assert "compiling once for this machine, in another wristctl process" in first
    assert doc["folder"] in first and "numpy reference" in first
    # No second compile was started: nothing wrote the log or the cache.
    assert not (Path(doc["folder"]) / backend.COMPILE_LOG).exists()
    assert not list(Path(doc["folder"]).glob("*.nbi"))


def test_a_named_backend_is_never_replaced(tmp_path: Path) -> None:
    # WRISTCTL_STATICS=numpy: the reference, and no compile started for it.
    doc, err = _probe(tmp_path, "background", hold=False, statics="numpy")
    assert doc["numpy"] and doc["in_use"] == "numpy"
    assert "compile" not in err
    assert not (tmp_path / "numba").exists() or not list((tmp_path / "numba").rglob("*.nbi"))


def test_a_bad_compile_mode_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(backend.ENV_VAR, raising=False)
    monkeypatch.setenv(backend.COMPILE_ENV_VAR, "later")
    with pytest.raises(ValueError, match=r"WRISTCTL_KERNEL_COMPILE must be one of "
                                         r"\('foreground', 'background'\), got 'later'"):
        backend.solver_for(None)  # refused before the geometry is looked at


@pytest.mark.slow
def test_the_background_compile_fills_the_cache_for_the_next_command(tmp_path: Path) -> None:
    import fcntl

    doc, err = _probe(tmp_path, "background", hold=False)
    assert doc["cold"] and doc["numpy"] and doc["in_use"] == "numpy"
    first = err.splitlines()[0]
    assert "compiles once for this machine, in a background process" in first
    assert doc["folder"] in first
    folder = Path(doc["folder"])
    with open(folder / backend.COMPILE_LOCK) as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)  # the worker holds it until it exits
    assert "done:" in (folder / backend.COMPILE_LOG).read_text(encoding="utf-8")
    again, err = _probe(tmp_path, "background", hold=False)
    assert not again["cold"] and not again["numpy"] and again["in_use"] == "numba"
    assert "compile" not in err


TINY_MOTOR = """\
name: tiny-motor
description: one stiffening step
space: motor
moves: [M3]
stiffness_changes: true
waypoints:
  - {m1_deg: 0.0, m2_deg: 0.0, m3_mm: 0.0, dwell_s: 0.2}
  - {m3_mm: 1.0, dwell_s: 0.2}
"""

FOLDER = r"""
from wristctl.statics import backend, kernel
print(backend.kernel_cache_is_cold(kernel)[1])
"""


def test_run_on_a_cold_cache_solves_on_numpy_and_its_summary_says_so(tmp_path: Path) -> None:
    import fcntl

    env = {k: v for k, v in os.environ.items()
           if k not in (backend.ENV_VAR, backend.COMPILE_ENV_VAR)}  # the command's default
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba")
    env["WRISTCTL_CACHE_DIR"] = str(tmp_path / "wristctl")
    folder = Path(subprocess.run([sys.executable, "-c", FOLDER], env=env, check=True,
                                 capture_output=True, text=True).stdout.strip())
    folder.mkdir(parents=True, exist_ok=True)
    scene = tmp_path / "tiny-motor.yaml"
    scene.write_text(TINY_MOTOR, encoding="utf-8")
    with open(folder / backend.COMPILE_LOCK, "w") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)  # a compile "in progress"
        out = subprocess.run([sys.executable, "-m", "wristctl", "run", str(scene), "--json"],
                             env=env, cwd=tmp_path, capture_output=True, text=True,
                             timeout=600)
    assert out.returncode == 0, out.stderr
    first = out.stderr.splitlines()[0]
    assert first.startswith("wristctl: the statics kernel is compiling once for this machine")
    assert str(folder) in first
    summary = json.loads(out.stdout)
    assert summary["statics_backend"] == "numpy" and summary["final_state"] == "READY"
    validate_summary(summary)  # the key is in the (strict) schema


#: A command whose worker ends before it does: the worker is reaped, not left a zombie.
REAPED = r"""
import fcntl, glob, json, os, threading
from wristctl.statics import backend, kernel
from wristctl.statics import WristModel
WristModel.from_config()
folder = backend.kernel_cache_is_cold(kernel)[1]
with open(os.path.join(folder, backend.COMPILE_LOCK)) as fh:
    fcntl.flock(fh, fcntl.LOCK_EX)  # the worker has exited
reaper = next(t for t in threading.enumerate() if t.name == "wristctl-compile-reaper")
reaper.join(timeout=120)
children = []
for stat in glob.glob("/proc/[0-9]*/stat"):
    try:
        fields = open(stat).read().rsplit(")", 1)[1].split()
    except OSError:
        continue  # a process that ended meanwhile
    if int(fields[1]) == os.getpid():
        children.append(fields[0])
print(json.dumps({"reaper_alive": reaper.is_alive(), "children_states": children}))
"""


@pytest.mark.slow
def test_a_worker_that_ends_first_is_reaped(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items()
           if k not in (backend.ENV_VAR, backend.COMPILE_ENV_VAR)}
    env.update(NUMBA_CACHE_DIR=str(tmp_path / "numba"), WRISTCTL_KERNEL_COMPILE="background")
    out = subprocess.run([sys.executable, "-c", REAPED], env=env, capture_output=True,
                         text=True, check=True, timeout=900)
    doc = json.loads(out.stdout.strip().splitlines()[-1])
    assert doc == {"reaper_alive": False, "children_states": []}
