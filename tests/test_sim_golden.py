"""Frame logs of deterministic simulated runs, pinned frame by frame by meaning.

The references in ``tests/data/sim_golden/`` are frame logs of the simulator:

* ``run_*``: ``can.asc`` of :func:`~wristctl.session.run_scene` on the
  built-in virtual wrist (the controller's view of the bus), without its date lines
  and channel column (see :func:`_without_channel`),
  for the ODrive drives and for a mix of MIT motors (DAMIAO, CubeMars) and an ODrive;
* ``wrist_*``: the virtual wrist's own frame log (every frame it received and sent,
  with its simulated time) under a scripted host, on the loopback channel and on the
  timing-model medium.

A run is compared with its reference by what each frame means
(:mod:`tests.frame_meaning`): the frames, their order, ids, commands, states and
integers exactly, floats within a tolerance derived from the quantity (1e-9 of the
unit plus float32 rounding, one LSB for fixed-point fields).  The last bits of a
float depend on the CPU, the BLAS kernels and the compiler, so a reference pinned to
bytes would hold only on the machine that recorded it.

The mechanism is pinned: ``tests/data/sim_golden/config/`` holds the ``wrist.yaml``
and ``motors.yaml`` the references were recorded with, so a change of the default
mechanism does not read as a change of the simulator.

Regenerate (only after a deliberate, explained change of behaviour) with
``python -m tests.test_sim_golden`` from the repository's root.
"""

from __future__ import annotations

import gzip
import math
import struct
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from tests.frame_meaning import FrameMeaning, differences, parse_asc_line, parse_wrist_line

from wristctl.canbus import mit, odrive
from wristctl.canbus.odrive import AxisState, commands, layout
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

    (With the MIT motors the enable waits for the ODrive's next heartbeat, at 0.1 s,
    while the MIT motors answer only the enter frame: their feedback is 0.094 s old
    when the run starts, inside the 0.1 s feedback timeout, since the ODrive's
    firmware check and watchdog read-back put the enter frames 4 ms after the start.)
    """
    from wristctl.session import prepare, run_scene

    prepared = prepare(SCENE, motors_path=motors, table_progress=False)
    record = directory / "rec"
    summary = run_scene(SCENE, prepared=prepared, record_dir=record, handle_signals=False)
    assert not summary["faults"], summary["faults"]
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
            host.send(commands.encode_set_axis_state(m.node_id, AxisState.CLOSED_LOOP_CONTROL))
        else:
            host.send(mit.encode_enter(m.node_id))
    dt, k, w = 0.002, 0, 2.0 * math.pi * 1.0
    while k * dt < seconds:
        t = k * dt
        for j, m in enumerate(cfg.motors):
            a = (0.3 if j < 2 else 0.02) * math.sin(w * t + j)
            if m.protocol == "odrive":
                host.send(commands.encode_set_input_pos(m.node_id, a, 0.1 * math.cos(w * t), 0.0))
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


def meaning_of(name: str, directory: Path) -> FrameMeaning:
    """The codecs' view of case ``name``'s drives."""
    motors = mit_motors(directory) if "mit" in name else None
    return FrameMeaning(load_motors_config(motors))


def parser_of(name: str):
    return parse_asc_line if name.startswith("run_") else parse_wrist_line


@pytest.mark.parametrize("name", sorted(CASES))
def test_frame_log_means_what_the_reference_means(name: str, tmp_path: Path) -> None:
    got, want = CASES[name](tmp_path), reference(name)
    found = differences(got, want, meaning_of(name, tmp_path), parser_of(name))
    assert not found, f"{name} differs from its reference:\n" + "\n".join(found)


def _replace_frame(line: str, data: bytes) -> str:
    """An ASC frame line with other data bytes."""
    head = line.split(" d 8 ")[0]
    return f"{head} d 8 " + " ".join(f"{b:02X}" for b in data)


def _frame_index(lines: list[str], arbitration_id: int, *, position: float | None = None
                 ) -> int:
    """The first frame line of ``arbitration_id`` (whose float32 at bytes 0..3 exceeds
    ``position`` in magnitude, when given)."""
    for i, line in enumerate(lines):
        f = parse_asc_line(i, line)
        if f is None or f.arbitration_id != arbitration_id or f.is_remote_frame:
            continue
        if position is None or abs(struct.unpack("<f", f.data[:4])[0]) > position:
            return i
    raise AssertionError(f"no frame 0x{arbitration_id:X} in the reference")


SET_INPUT_POS_M1 = layout.arbitration_id(1, odrive.Command.SET_INPUT_POS)
HEARTBEAT_M2 = layout.arbitration_id(2, odrive.Command.HEARTBEAT)


def _set_input_pos(line: str) -> tuple[float, int, int]:
    f = parse_asc_line(0, line)
    assert f is not None
    return struct.unpack("<fhh", f.data)


def _perturbed(kind: str, lines: list[str]) -> list[str]:
    out = list(lines)
    i = _frame_index(out, SET_INPUT_POS_M1, position=0.01)
    pos, vel, trq = _set_input_pos(out[i])
    if kind == "setpoint off by 1e-6 rev":
        out[i] = _replace_frame(out[i], struct.pack("<fhh", pos + 1e-6, vel, trq))
    elif kind == "feed-forward off by 2 LSB":
        out[i] = _replace_frame(out[i], struct.pack("<fhh", pos, vel + 2, trq))
    elif kind == "frame missing":
        del out[i]
    elif kind == "two frames swapped":
        out[i], out[i + 1] = out[i + 1], out[i]
    elif kind == "another axis state":
        j = _frame_index(out, HEARTBEAT_M2)
        f = parse_asc_line(j, out[j])
        assert f is not None
        data = bytearray(f.data)
        data[4] = odrive.AxisState.IDLE if data[4] != odrive.AxisState.IDLE else \
            odrive.AxisState.CLOSED_LOOP_CONTROL
        out[j] = _replace_frame(out[j], bytes(data))
    elif kind == "frame 1 ms late":
        f = parse_asc_line(i, out[i])
        assert f is not None
        out[i] = out[i].replace(f"{f.t_s:.6f}", f"{f.t_s + 0.001:.6f}", 1)
    else:
        raise AssertionError(kind)
    return out


@pytest.mark.parametrize("kind", ["setpoint off by 1e-6 rev", "feed-forward off by 2 LSB",
                                  "frame missing", "two frames swapped", "another axis state",
                                  "frame 1 ms late"])
def test_a_wrong_frame_is_caught(kind: str, tmp_path: Path) -> None:
    want = reference("run_odrive")
    found = differences(_perturbed(kind, want), want, meaning_of("run_odrive", tmp_path),
                        parse_asc_line)
    assert found, f"a reference with its {kind} compares equal to the original"


def test_rounding_differences_are_not_changes(tmp_path: Path) -> None:
    """What another CPU computes: a float32 one ULP away, a feed-forward one LSB away,
    a near-zero setpoint at another tiny value (the case that failed on another CPU)."""
    want = reference("run_odrive")
    got = list(want)
    i = _frame_index(got, SET_INPUT_POS_M1, position=0.01)
    pos, vel, trq = _set_input_pos(got[i])
    got[i] = _replace_frame(got[i], struct.pack("<fhh", float(np.nextafter(
        np.float32(pos), np.float32(np.inf))), vel + 1, trq))
    j = _frame_index(got, SET_INPUT_POS_M1)
    assert abs(_set_input_pos(got[j])[0]) < 1e-9
    got[j] = _replace_frame(got[j], struct.pack("<fhh", 2.04e-17, *_set_input_pos(got[j])[1:]))
    assert not differences(got, want, meaning_of("run_odrive", tmp_path), parse_asc_line)


def test_mit_fields_compare_to_one_lsb(tmp_path: Path) -> None:
    """An MIT command's position one LSB away is rounding; two LSB is a change."""
    want = reference("wrist_mit_loopback")
    meaning = meaning_of("wrist_mit_loopback", tmp_path)
    i = next(k for k, line in enumerate(want)
             if line.split()[1] == "rx" and line.split()[2] == "005"
             and not line.endswith("fc"))
    words = want[i].split()
    data = bytearray(bytes.fromhex(words[5]))

    def with_position_step(step: int) -> list[str]:
        p = ((data[0] << 8) | data[1]) + step
        new = bytes([p >> 8, p & 0xFF]) + bytes(data[2:])
        out = list(want)
        out[i] = " ".join([*words[:5], new.hex()])
        return out

    assert not differences(with_position_step(1), want, meaning, parse_wrist_line)
    assert differences(with_position_step(2), want, meaning, parse_wrist_line)


def main() -> int:
    """Rewrite the references from the simulator as it is now."""
    import os
    import tempfile

    os.environ[CONFIG_DIR_ENV] = str(PINNED_CONFIG)
    for name, case in CASES.items():
        with tempfile.TemporaryDirectory() as d:
            lines = case(Path(d))
        text = "\n".join(lines) + "\n"
        path = DATA / f"{name}.txt.gz"
        if path.is_file() and gzip.decompress(path.read_bytes()).decode("utf-8") == text:
            print(f"{name}: {len(lines)} lines, unchanged")
            continue  # rewriting would change only the gzip header's time
        with gzip.open(path, "wt", encoding="utf-8", compresslevel=9) as fh:
            fh.write(text)
        print(f"{name}: {len(lines)} lines, rewritten")
    return 0


if __name__ == "__main__":
    sys.exit(main())
