"""numba's cache of the compiled kernel: whether it is warm, the stamp that tells so
without numba, and the background process that fills a cold one.

Whether the cache is cold is numba's own test (:func:`kernel_cache_is_cold`), which
needs numba imported (0.3 s of CPU).  A first command on a machine, whose cache is
cold, would pay that only to learn that it solves on the numpy reference; so every
process that finds the kernel in the cache, and the worker that compiled it, leaves
a *warm stamp* in wristctl's cache folder (:func:`warm_stamp`), and a command without
the stamp takes the cache as cold without asking numba.  A stamp that is wrong costs
at most one run either way: a missing one (a cache filled otherwise), one run on
numpy whose worker finds the cache warm and writes the stamp; a stale one (a cache
removed since), numba's check as before, which removes it.

:func:`start_background_compile` starts the worker
(:mod:`wristctl.statics.compile_worker`) under a lock in wristctl's cache folder.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import sys
import time
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any

from wristctl.disk_cache import cache_dir, write_entry

#: The kernel entry points a command uses (the worker compiles these).
ENTRY_POINTS = ("solve", "condensed_stiffness", "final_hessian")

#: Files in wristctl's cache folder: the lock a compile holds for its lifetime, and
#: the compile worker's output.
COMPILE_LOCK = "wristctl-compile.lock"
COMPILE_LOG = "wristctl-compile.log"

#: numba's settings that choose which cache it reads or what it compiles for.
_NUMBA_SETTINGS = ("NUMBA_CACHE_DIR", "NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES")


def kernel_cache_is_cold(kernel: Any) -> tuple[bool, str]:
    """Whether numba will compile the kernel's entry points (rather than load them),
    and the folder it caches them in.

    The answer is numba's own test of its cache: an entry point is warm when its index
    was written by this numba for this very source (numba stamps the index with a digest
    of the source file, not its modification time: a reinstall or a checkout that
    rewrites ``kernel.py`` unchanged keeps the cache) and holds an overload for this
    machine's code generator (CPU name and features) and this function's bytecode.
    When numba's cache cannot be read this way, the answer is ``(False, "")``: nothing
    is claimed.
    """
    folder = ""
    for name in ENTRY_POINTS:
        dispatcher = getattr(kernel, name)
        cache = getattr(dispatcher, "_cache", None)
        load_index = getattr(getattr(cache, "_cache_file", None), "_load_index", None)
        if load_index is None:
            return False, ""
        folder = str(cache.cache_path)
        machine = dispatcher.targetctx.codegen().magic_tuple()
        if not overload_is_cached(load_index(), machine, dispatcher.py_func):
            return True, folder
    return False, folder


def overload_is_cached(overloads: dict, machine: tuple, py_func: Callable) -> bool:
    """Whether numba's cache index ``overloads`` (as its ``_load_index`` returns it:
    empty when stale) holds a compiled overload of ``py_func`` for the code generator
    ``machine`` (``codegen.magic_tuple()``).

    numba keys an overload by ``(signature, magic tuple, (sha256 of the bytecode,
    sha256 of the closure))``; the kernel's functions have no closure.
    """
    code = hashlib.sha256(py_func.__code__.co_code).hexdigest()
    return any(len(key) == 3 and key[1] == machine and key[2][0] == code
               for key in overloads)


def warm_stamp() -> Path | None:
    """The file whose presence says that numba's cache held the kernel for this
    installation, interpreter and CPU; None when numba is not installed.

    Its name is a digest of what numba's cache depends on: the kernel's source and
    path, numba's installation (its package file's path, size and modification time:
    an upgrade rewrites it), the interpreter, the CPU (:func:`cpu_identity`) and
    numba's cache and CPU settings in the environment.  Nothing here imports numba.
    """
    spec = importlib.util.find_spec("numba")
    if spec is None or spec.origin is None:
        return None
    st = os.stat(spec.origin)
    doc = {
        "kernel": _kernel_source(),
        "numba": [spec.origin, st.st_size, st.st_mtime_ns],
        "python": [sys.version, sys.implementation.cache_tag],
        "cpu": cpu_identity(),
        "settings": {k: os.path.abspath(os.environ[k]) if k == "NUMBA_CACHE_DIR" else
                     os.environ[k] for k in _NUMBA_SETTINGS if os.environ.get(k, "").strip()},
    }
    key = hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()
    return cache_dir() / f"kernel-warm-{key[:24]}.json"


@cache
def _kernel_source() -> list[str]:
    """The kernel's path and source digest (read once: a running process's source
    does not change)."""
    kernel = Path(__file__).with_name("kernel.py")
    return [str(kernel), hashlib.sha256(kernel.read_bytes()).hexdigest()]


def cpu_identity() -> str:
    """The processor numba compiles for: the first processor's model and feature flags
    from ``/proc/cpuinfo`` (Linux), else the platform's name for it."""
    fields = ("model name", "flags", "Features", "CPU part", "CPU implementer")
    found: dict[str, str] = {}
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if not line.strip():
                    break  # the end of the first processor's block
                key, _, value = line.partition(":")
                if key.strip() in fields:
                    found[key.strip()] = value.strip()
    except OSError:
        found = {}  # no /proc (not Linux): the platform's name below
    if found:
        return json.dumps(found, sort_keys=True)
    import platform

    return f"{platform.machine()} {platform.processor()}"


def record_warm_cache(stamp: Path, folder: str) -> None:
    """Leave the warm stamp ``stamp`` (:func:`warm_stamp`), naming numba's cache
    ``folder``."""
    write_entry(stamp.parent, stamp.name,
                {"numba_cache": folder, "written": time.strftime("%Y-%m-%dT%H:%M:%S%z")},
                "the note that the statics kernel is compiled",
                "the next command asks numba whether its cache is warm")


def note_warm_cache(kernel: Any) -> None:
    """After the kernel's entry points were loaded or compiled in this process (its
    first solve): leave the warm stamp if it is missing and numba's cache holds them
    (a foreground compile, or a cache filled before the stamps existed).  Once per
    process."""
    global _noted
    if _noted:
        return
    _noted = True
    stamp = warm_stamp()
    if stamp is None or stamp.exists():
        return
    cold, folder = kernel_cache_is_cold(kernel)
    if not cold and folder:
        record_warm_cache(stamp, folder)


_noted = False


def numba_cache_place() -> str:
    """Where numba caches the kernel, told without importing numba (numba's rule:
    ``$NUMBA_CACHE_DIR``, else the source's ``__pycache__`` where it can be written,
    else numba's user-wide cache folder)."""
    env = os.environ.get("NUMBA_CACHE_DIR", "").strip()
    if env:
        return os.path.abspath(env)
    here = os.path.dirname(os.path.abspath(__file__))
    if os.access(here, os.W_OK):
        return os.path.join(here, "__pycache__")
    return "numba's user cache folder"


def start_background_compile(import_kernel: Callable[[], Any]) -> bool:
    """When the kernel's cache is cold, start a process that fills it (unless another
    command's compile is running) and say so on stderr; True when this process should
    solve on the numpy reference meanwhile.

    ``import_kernel`` imports the kernel's module (numba with it); it is called only
    when the warm stamp is there.  The compile worker
    (:mod:`wristctl.statics.compile_worker`) holds an exclusive ``flock`` on
    ``wristctl-compile.lock`` in wristctl's cache folder for its whole life: of two
    commands starting at once, one starts the compile, the other sees the lock held
    and starts none.  The worker runs in a session of its own at the lowest priority,
    writing to ``wristctl-compile.log`` there; this process reaps it when it ends
    first (a thread waits for it, and says so when the compile failed), else it is
    left to finish its compile.  False when numba is not installed or cannot be
    imported (the caller says so), when the cache is warm, and when the cache folder
    cannot be written: the kernel then compiles in this process, in the foreground,
    with the usual notice.
    """
    import fcntl
    import subprocess
    import threading

    stamp = warm_stamp()
    if stamp is None:
        return False
    place = numba_cache_place()
    if stamp.exists():  # seen warm here: numba's own test
        try:
            kernel = import_kernel()
        except ImportError:
            return False  # the caller says that numba cannot be imported
        cold, place = kernel_cache_is_cold(kernel)
        if not cold:
            return False
        stamp.unlink(missing_ok=True)  # stale: this cache was removed since
    folder = str(cache_dir())
    try:
        os.makedirs(folder, exist_ok=True)
        fd = os.open(os.path.join(folder, COMPILE_LOCK), os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        sys.stderr.write(f"wristctl: cannot compile the statics kernel in the background "
                         f"({folder}: {exc.strerror or exc}); compiling it now\n")
        return False
    log_path = os.path.join(folder, COMPILE_LOG)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            sys.stderr.write(
                "wristctl: the statics kernel is compiling once for this machine, in another "
                f"wristctl process (log: {log_path}; cached in {place}); this run solves on "
                "the numpy reference meanwhile (the same equilibria to 1e-12 m)\n")
            sys.stderr.flush()
            return True
        # The worker runs in the cache folder (the command's folder may be removed
        # before the compile ends, and numba asks for the working folder), so it
        # imports this very wristctl by absolute path.
        import wristctl

        package_root = os.path.dirname(os.path.dirname(os.path.abspath(wristctl.__file__)))
        paths = [package_root] + [os.path.abspath(p) for p in
                                  os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(paths)}
        try:
            with open(log_path, "w", encoding="utf-8") as log:
                proc = subprocess.Popen(
                    [sys.executable, "-m", "wristctl.statics.compile_worker", str(fd)],
                    stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                    pass_fds=(fd,), start_new_session=True, cwd=folder, env=env)
        except OSError as exc:
            sys.stderr.write(f"wristctl: cannot start the background compile of the statics "
                             f"kernel ({exc.strerror or exc}); compiling it now\n")
            return False
    finally:
        os.close(fd)  # the worker's copy keeps the lock
    threading.Thread(target=_reap, args=(proc, log_path), name="wristctl-compile-reaper",
                     daemon=True).start()
    sys.stderr.write(
        "wristctl: the statics kernel compiles once for this machine, in a background "
        f"process (pid {proc.pid}, 15-30 s of CPU at low priority; cached in {place}, log "
        f"{log_path}); this run solves on the numpy reference meanwhile (the same "
        "equilibria to 1e-12 m), later runs load the kernel\n")
    sys.stderr.flush()
    return True


def _reap(proc: Any, log_path: str) -> None:
    """Wait for the compile worker; say so when it failed (its log says why)."""
    code = proc.wait()
    if code != 0:
        sys.stderr.write(f"wristctl: the background compile of the statics kernel failed "
                         f"(exit status {code}; its log: {log_path}); later runs try again\n")
        sys.stderr.flush()
