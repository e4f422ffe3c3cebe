"""Fill numba's cache with the statics kernel, in a process of its own.

``python -m wristctl.statics.compile_worker LOCK_FD`` is what
:func:`wristctl.statics.kernel_cache.start_background_compile` runs while a command that found
the cache cold solves on the numpy reference: it compiles the entry points a command
uses (``solve``, ``condensed_stiffness``, ``final_hessian``) by building the built-in
model on the kernel, then exits.  ``LOCK_FD`` is an inherited descriptor of the compile
lock file, locked (``flock``) by the parent: the lock lasts as long as this process, so
a second command that starts meanwhile sees it held and starts no second compile.
Its output goes to the log file the parent opened (``wristctl-compile.log`` in
wristctl's cache folder), which ends with numba's cache folder; it leaves the warm
stamp (:func:`wristctl.statics.kernel_cache.warm_stamp`) that tells the next command
to load the kernel.  It runs at the lowest CPU priority, so that the command it serves
keeps the processor.
"""

from __future__ import annotations

import os
import sys
import time


def main(argv: list[str]) -> int:
    """Compile the kernel into the cache; 0 when done.

    Parameters
    ----------
    argv : list of str
        ``[LOCK_FD]``: the descriptor of the held compile lock (kept open until exit).
    """
    if len(argv) != 1 or not argv[0].isdigit():
        sys.stderr.write("usage: python -m wristctl.statics.compile_worker LOCK_FD "
                         f"(the descriptor of the held compile lock), got {argv}\n")
        return 2
    os.nice(19)  # the command this compile serves goes first
    os.environ["WRISTCTL_STATICS"] = "numba"  # compile here, never hand back to numpy
    t0, c0 = time.perf_counter(), time.process_time()
    print(f"wristctl compile worker (pid {os.getpid()}): compiling the statics kernel "
          f"into numba's cache, started {time.strftime('%Y-%m-%d %H:%M:%S')}", flush=True)
    _lower_autogroup()
    from wristctl.paths import default_config_dir
    from wristctl.statics.model import WristModel

    # Building a model on the kernel solves its neutral state (``solve``) and loads the
    # entry points a loop reaches lazily (``condensed_stiffness``, ``final_hessian``).
    # The built-in model: the compiled types do not depend on the geometry.
    WristModel.from_config(default_config_dir() / "wrist.yaml")
    from wristctl.statics import kernel
    from wristctl.statics.kernel_cache import kernel_cache_is_cold, record_warm_cache, warm_stamp

    cold, folder = kernel_cache_is_cold(kernel)
    if cold:  # numba compiled in memory only
        print(f"numba could not cache the kernel (in {folder or 'its cache folder'}): every "
              "command compiles it again", flush=True)
        return 1
    stamp = warm_stamp()
    if stamp is not None:
        record_warm_cache(stamp, folder)
    print(f"done: {time.perf_counter() - t0:.1f} s wall, {time.process_time() - c0:.1f} s "
          f"CPU; cached in {folder}", flush=True)
    return 0


def _lower_autogroup() -> None:
    """Give this process's autogroup the lowest priority too, where Linux has them.

    The worker runs in a session of its own, and with autogroup scheduling (Linux's
    ``CONFIG_SCHED_AUTOGROUP``, on where ``/proc/sys/kernel/sched_autogroup_enabled``
    is 1) a session is a group of its own, which the scheduler weighs against the
    command's group as an equal: a nice value ranks a process only within its group.
    The group's own nice value is ``/proc/self/autogroup`` (sched(7)); raising it is
    allowed to any process.  Without autogroups the file is missing and ``nice``
    alone ranks the worker; the log says which.
    """
    path = "/proc/self/autogroup"
    try:
        with open(path, "w", encoding="ascii") as fh:
            fh.write("19")
    except OSError as exc:
        print(f"autogroup priority left as it is ({path}: {exc.strerror or exc}); "
              "the process runs at nice 19", flush=True)
        return
    print("autogroup nice 19 (the command's session keeps the processor)", flush=True)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
