"""Frame logs of deterministic simulated runs, pinned frame by frame.

The references in ``tests/data/sim_golden/`` were recorded with the simulator as it
was before the fast simulator of issue 13 (per-drive scalar models, a ``can.Message``
per receiver in the loopback); the simulator must reproduce them byte for byte:

* ``run_*``: ``can.asc`` of :func:`~wristctl.control.session.run_scene` on the
  built-in virtual wrist (the controller's view of the bus), without its date lines
  and channel column (see :func:`_without_channel`),
  for the ODrive drives and for a mix of MIT motors (DAMIAO, CubeMars) and an ODrive;
* ``wrist_*``: the virtual wrist's own frame log (every frame it received and sent,
  with its simulated time) under a scripted host, on the loopback channel and on the
  timing-model medium.

The mechanism is pinned: ``tests/data/sim_golden/config/`` holds the ``wrist.yaml``
and ``motors.yaml`` the references were recorded with (the defaults before issue 12
made the identified model the default), so a change of the default mechanism does
not read as a change of the simulator.

Regenerate (only after a deliberate, explained change of behaviour) with
``python tests/test_sim_golden.py``.
"""

from __future__ import annotations

import gzip
import math
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from wristctl.canbus import mit, odrive
from wristctl.canbus.odrive import AxisState
from wristctl.clock import SimClock
from wristctl.config.motors import load_motors_config
from wristctl.paths import CONFIG_DIR_ENV
from wristctl.sim import SimMedium, VirtualWrist
from wristctl.sim.loopback import LoopbackChannel

DATA = Path(__file__).parent / "data" / "sim_golden"
SCENE = DATA / "short_tilt.yaml"
#: The mechanism and drives the references were recorded with.
PINNED_CONFIG = DATA / "config"


@pytest.fixture(autouse=True)
def _pinned_config(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(CONFIG_DIR_ENV, str(PINNED_CONFIG))


def mit_motors(directory: Path) -> Path:
    """``motors.yaml`` with M1 a DAMIAO DM4310, M2 a CubeMars AK80-9, M3 the ODrive screw
    (the cross-process cases' MIT rig, read from the pinned ``motors.yaml``)."""
    from tests.hil_cases import mit_rig_motors

    return mit_rig_motors(directory)


def run_log(directory: Path, motors: Path | None) -> list[str]:
    """``can.asc`` of the short scene on the virtual wrist, without its date lines.

    (With the MIT motors the controller stops at 0.1 s on stale MIT feedback, a
    deterministic fault path, which is pinned as it is.)
    """
    from wristctl.control.session import prepare, run_scene

    prepared = prepare(SCENE, motors_path=motors, table_progress=False)
    record = directory / "rec"
    summary = run_scene(SCENE, prepared=prepared, record_dir=record, handle_signals=False)
    assert bool(summary["faults"]) == (motors is not None)
    lines = (record / "can.asc").read_text(encoding="utf-8").splitlines()
    return [_without_channel(ln) for ln in lines
            if not ln.startswith(("date ", "Begin Triggerblock"))]


def _without_channel(line: str) -> str:
    """An ASC frame line with its channel column blanked: python-can's ASC writer
    numbers a received frame's channel from the trailing digits of its name, and the
    loopback channel of ``run_scene`` is named after a random uuid."""
    parts = line.split(" ", 3)
    if len(parts) == 4 and parts[2].isdigit():
        return f"{parts[0]} {parts[1]} - {parts[3]}"
    return line


def _scripted_host(host, clock: SimClock, motors: Path | None, seconds: float) -> None:
    """Sinusoidal setpoints at 500 Hz to every drive, reading all feedback."""
    cfg = load_motors_config(motors)
    for m in cfg.motors:
        if m.protocol == "odrive":
            host.send(odrive.encode_set_axis_state(m.node_id, AxisState.CLOSED_LOOP_CONTROL))
        else:
            host.send(mit.encode_enter(m.node_id))
    dt, k, w = 0.002, 0, 2.0 * math.pi * 1.0
    while k * dt < seconds:
        t = k * dt
        for j, m in enumerate(cfg.motors):
            a = (0.3 if j < 2 else 0.02) * math.sin(w * t + j)
            if m.protocol == "odrive":
                host.send(odrive.encode_set_input_pos(m.node_id, a, 0.1 * math.cos(w * t), 0.0))
            else:
                host.send(mit.encode_command(m.node_id, m.mit_model, a, 0.0, 20.0, 0.5,
                                             0.0).message)
        k += 1
        clock.sleep_until(k * dt)
        while host.recv(timeout=0.0) is not None:
            pass


def wrist_log(medium: str, motors: Path | None, seconds: float = 1.0) -> list[str]:
    """The virtual wrist's frame log under the scripted host."""
    clock = SimClock()
    if medium == "loopback":
        channel = LoopbackChannel("golden")
        host, wbus = channel.connect(), channel.connect()
    else:
        sm = SimMedium(clock, 1_000_000, stuffing="actual")
        host, wbus = sm.connect(), sm.connect()
    with host, wbus:
        with VirtualWrist(wbus, clock=clock, motors=load_motors_config(motors),
                          record=True) as wrist:
            _scripted_host(host, clock, motors, seconds)
        return [f"{f.t!r} {f.direction} {f.arbitration_id:03X} {int(f.is_extended_id)}"
                f"{int(f.is_remote_frame)} {f.dlc} {f.data.hex()}" for f in wrist.frame_log]


CASES: dict[str, Callable[[Path], list[str]]] = {
    "run_odrive": lambda d: run_log(d, None),
    "run_mit": lambda d: run_log(d, mit_motors(d)),
    "wrist_odrive_loopback": lambda d: wrist_log("loopback", None),
    "wrist_odrive_medium": lambda d: wrist_log("medium", None),
    "wrist_mit_loopback": lambda d: wrist_log("loopback", mit_motors(d)),
}


def reference(name: str) -> list[str]:
    with gzip.open(DATA / f"{name}.txt.gz", "rt", encoding="utf-8") as fh:
        return fh.read().splitlines()


@pytest.mark.parametrize("name", sorted(CASES))
def test_frame_log_matches_the_reference(name: str, tmp_path: Path) -> None:
    got, want = CASES[name](tmp_path), reference(name)
    for i, (g, w) in enumerate(zip(got, want, strict=False)):
        assert g == w, f"{name}: frame line {i} differs:\n got  {g}\n want {w}"
    assert len(got) == len(want), f"{name}: {len(got)} lines, reference has {len(want)}"


def main() -> int:
    """Rewrite the references from the simulator as it is now."""
    import os
    import tempfile

    os.environ[CONFIG_DIR_ENV] = str(PINNED_CONFIG)
    for name, case in CASES.items():
        with tempfile.TemporaryDirectory() as d:
            lines = case(Path(d))
        with gzip.open(DATA / f"{name}.txt.gz", "wt", encoding="utf-8", compresslevel=9,
                       ) as fh:
            fh.write("\n".join(lines) + "\n")
        print(f"{name}: {len(lines)} lines")
    return 0


if __name__ == "__main__":
    sys.exit(main())
