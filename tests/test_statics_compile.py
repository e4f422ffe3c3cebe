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
from wristctl.statics import backend, kernel_cache

#: A command's model-building step, with the compile lock already held by someone else
#: when ``hold`` is given (as a second command starting meanwhile sees it).
PROBE = r"""
import fcntl, json, os, sys
from wristctl.disk_cache import cache_dir
from wristctl.statics import kernel_cache
held = None
if sys.argv[1] == "hold":
    os.makedirs(cache_dir(), exist_ok=True)
    held = open(cache_dir() / kernel_cache.COMPILE_LOCK, "w")
    fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
from wristctl.statics import WristModel, backend
from wristctl.statics.solver import solve_equilibrium
model = WristModel.from_config()
numba_imported = "numba" in sys.modules
from wristctl.statics import kernel
cold, folder = kernel_cache.kernel_cache_is_cold(kernel)
print(json.dumps({"cold": cold, "folder": folder, "numpy": model._solve is solve_equilibrium,
                  "in_use": backend.backend_in_use(), "numba_imported": numba_imported,
                  "stamp": kernel_cache.warm_stamp().exists(), "own": str(cache_dir())}))
"""


def _env(tmp_path: Path, mode: str | None = None, statics: str | None = None) -> dict:
    """The command's environment with fresh, empty numba and wristctl caches."""
    env = {k: v for k, v in os.environ.items()
           if k not in (backend.ENV_VAR, backend.COMPILE_ENV_VAR)}
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba")
    env["WRISTCTL_CACHE_DIR"] = str(tmp_path / "wristctl")
    if mode is not None:
        env[backend.COMPILE_ENV_VAR] = mode
    if statics is not None:
        env[backend.ENV_VAR] = statics
    return env


def _probe(tmp_path: Path, mode: str | None, hold: bool,
           statics: str | None = None) -> tuple[dict, str]:
    out = subprocess.run([sys.executable, "-c", PROBE, "hold" if hold else "free"],
                         env=_env(tmp_path, mode, statics), capture_output=True, text=True,
                         check=True, timeout=600)
    return json.loads(out.stdout.strip().splitlines()[-1]), out.stderr


def test_a_compile_in_progress_elsewhere_leaves_this_command_on_numpy(tmp_path: Path) -> None:
    doc, err = _probe(tmp_path, "background", hold=True)
    assert doc["cold"] and doc["numpy"] and doc["in_use"] == "numpy"
    # A cache never seen warm is cold without asking numba (no stamp: no import).
    assert not doc["numba_imported"] and not doc["stamp"]
    first = err.splitlines()[0]
    assert "compiling once for this machine, in another wristctl process" in first
    assert str(tmp_path / "numba") in first and "numpy reference" in first
    # No second compile was started: nothing wrote the log or the cache.
    assert not (Path(doc["own"]) / kernel_cache.COMPILE_LOG).exists()
    assert not list((tmp_path / "numba").rglob("*.nbi"))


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
    assert not doc["numba_imported"]
    first = err.splitlines()[0]
    assert "compiles once for this machine, in a background process" in first
    assert str(tmp_path / "numba") in first
    own = Path(doc["own"])
    with open(own / kernel_cache.COMPILE_LOCK) as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)  # the worker holds it until it exits
    log = (own / kernel_cache.COMPILE_LOG).read_text(encoding="utf-8")
    assert "done:" in log and doc["folder"] in log
    again, err = _probe(tmp_path, "background", hold=False)
    assert not again["cold"] and not again["numpy"] and again["in_use"] == "numba"
    assert again["stamp"] and "compile" not in err


def test_a_stale_stamp_is_checked_with_numba_and_removed(tmp_path: Path) -> None:
    # A stamp left by a cache that was removed since: numba's own test decides.
    env = _env(tmp_path, "background")
    stamp = subprocess.run(
        [sys.executable, "-c", "from wristctl.statics import kernel_cache\n"
         "print(kernel_cache.warm_stamp())"], env=env, capture_output=True, text=True,
        check=True).stdout.strip()
    Path(stamp).parent.mkdir(parents=True)
    Path(stamp).write_text("{}", encoding="utf-8")
    doc, err = _probe(tmp_path, "background", hold=True)
    assert doc["cold"] and doc["numpy"] and doc["numba_imported"]
    assert not doc["stamp"], "the stale stamp is removed"
    assert doc["folder"] in err.splitlines()[0], "numba named its own cache folder"


def test_a_warm_cache_leaves_its_stamp(tmp_path: Path) -> None:
    # The suite's own numba cache is warm (foreground mode): a model built on it
    # leaves the stamp in an empty wristctl cache.
    env = {k: v for k, v in os.environ.items() if k != backend.ENV_VAR}
    env["WRISTCTL_CACHE_DIR"] = str(tmp_path / "wristctl")
    env[backend.COMPILE_ENV_VAR] = "foreground"
    code = ("import json\nfrom wristctl.statics import WristModel, kernel, kernel_cache\n"
            "WristModel.from_config()\ncold, folder = kernel_cache.kernel_cache_is_cold(kernel)\n"
            "s = kernel_cache.warm_stamp()\nprint(json.dumps({'cold': cold, 'stamp': s.exists(),"
            " 'named': json.loads(s.read_text())['numba_cache'] if s.exists() else None,"
            " 'folder': folder}))")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True, timeout=600)
    doc = json.loads(out.stdout.strip().splitlines()[-1])
    assert not doc["cold"] and doc["stamp"] and doc["named"] == doc["folder"]


def test_the_stamp_is_named_by_what_the_cache_depends_on(monkeypatch, tmp_path) -> None:
    monkeypatch.setenv("WRISTCTL_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("NUMBA_CPU_NAME", raising=False)
    plain = kernel_cache.warm_stamp()
    assert plain is not None and plain.parent == tmp_path
    assert kernel_cache.warm_stamp() == plain  # the same inputs, the same name
    monkeypatch.setenv("NUMBA_CPU_NAME", "generic")
    assert kernel_cache.warm_stamp() != plain  # numba compiles for another CPU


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

def test_run_on_a_cold_cache_solves_on_numpy_and_its_summary_says_so(tmp_path: Path) -> None:
    import fcntl

    env = _env(tmp_path)  # the command's default compile mode
    own = tmp_path / "wristctl"
    own.mkdir()
    scene = tmp_path / "tiny-motor.yaml"
    scene.write_text(TINY_MOTOR, encoding="utf-8")
    with open(own / kernel_cache.COMPILE_LOCK, "w") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)  # a compile "in progress"
        out = subprocess.run([sys.executable, "-m", "wristctl", "run", str(scene), "--json"],
                             env=env, cwd=tmp_path, capture_output=True, text=True,
                             timeout=600)
    assert out.returncode == 0, out.stderr
    first = out.stderr.splitlines()[0]
    assert first.startswith("wristctl: the statics kernel is compiling once for this machine")
    assert str(tmp_path / "numba") in first
    summary = json.loads(out.stdout)
    assert summary["statics_backend"] == "numpy" and summary["final_state"] == "READY"
    validate_summary(summary)  # the key is in the (strict) schema


#: A command whose worker ends before it does: the worker is reaped, not left a zombie.
REAPED = r"""
import fcntl, glob, json, os, threading
from wristctl.disk_cache import cache_dir
from wristctl.statics import WristModel, kernel_cache
WristModel.from_config()
with open(cache_dir() / kernel_cache.COMPILE_LOCK) as fh:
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
    out = subprocess.run([sys.executable, "-c", REAPED], env=_env(tmp_path, "background"),
                         capture_output=True, text=True, check=True, timeout=900)
    doc = json.loads(out.stdout.strip().splitlines()[-1])
    assert doc == {"reaper_alive": False, "children_states": []}
