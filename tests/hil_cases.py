"""Cross-process hardware-in-the-loop cases: ``wristctl sim`` and the controller as two
real processes on one CAN bus, in real time.

Not collected by default (the file name does not start with ``test_``):
``tests/test_sim_process.py`` runs this file in a child pytest, either inside a
private network namespace on python-can's ``udp_multicast`` interface, or directly
on SocketCAN ``vcan0`` where the kernel has one, or through an emulated slcan CAN–USB
adapter (``wristctl sim --slcan``, a pseudo-terminal; python-can's ``slcan`` interface
on the controller side).  ``WRISTCTL_HIL_BUS`` names the bus (``udp_multicast``,
``vcan0`` or ``slcan``); without it every case is skipped with that reason.  The
``test_slcan_*`` cases are the slcan ones (the parent selects them with ``-k``).

Every process started here is stopped with bounded waits and killed on failure.
Scenes are shortened (dwells ≤ 0.3 s, at most four waypoints, one cone cycle) so the
whole file stays within tens of seconds; the behaviour is the full scene's.
"""

from __future__ import annotations

import itertools
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml

from wristctl.paths import default_config_file
from wristctl.schema import validate_summary
from wristctl.sim.process import SimProcess

BUS = os.environ.get("WRISTCTL_HIL_BUS")
# With WRISTCTL_HIL_FIFO=1 and where permitted (root without a user namespace), both
# processes run SCHED_FIFO, the controller above the wrist (see test_hil_processes).
CHRT = os.environ.get("WRISTCTL_HIL_CHRT") == "1"
SIM_PRIORITY = ["chrt", "-f", "20"] if CHRT else []
CONTROLLER_PRIORITY = ["chrt", "-f", "30"] if CHRT else []
# The loop rate of the HIL runs: the frames, the safety and the pose stream are the
# same at any rate; what the rate costs across processes is measured by
# tools/bench_hil.py (500 Hz and 1 kHz), never asserted here.
# Over slcan the rate is 100 Hz: python-can's slcan interface reads the serial stream
# one byte per call (about 130 µs of CPU per received frame, measured here), and on a
# loaded two-core machine the controller then misses 20 cycles in a row at 200 Hz.
RATE = ["--rate", "100" if BUS == "slcan" else "200"]
pytestmark = pytest.mark.skipif(
    BUS not in ("udp_multicast", "vcan0", "slcan"),
    reason="run by tests/test_sim_process.py with WRISTCTL_HIL_BUS=udp_multicast|vcan0|slcan")
# python-can's slcan waits 2 s after opening the port by default, for a real adapter
# to boot; the emulated one is ready at once.
SLCAN_ENV = dict(os.environ, CAN_CONFIG=json.dumps({"sleep_after_open": 0}))

_GROUPS = itertools.count(10)


_SLCAN_CONFIG: list[Path] = []


def slcan_config_dir() -> Path:
    """The slcan rig's configuration: the built-in one with the drives' cyclic feedback
    halved (encoder estimates 100 Hz for the 100 Hz loop, Iq 10 Hz), because every
    received frame costs the controller about 130 µs of CPU in python-can's slcan;
    created once per process."""
    if not _SLCAN_CONFIG:
        folder = Path(tempfile.mkdtemp(prefix="wristctl-hil-slcan-config-"))
        doc = yaml.safe_load(default_config_file("motors.yaml").read_text())
        for m in doc["motors"]:
            m["cyclic_rates_hz"].update(encoder_estimates=100.0, iq=10.0)
        (folder / "motors.yaml").write_text(yaml.safe_dump(doc, sort_keys=False),
                                            encoding="utf-8")
        _SLCAN_CONFIG.append(folder)
    return _SLCAN_CONFIG[0]


def slcan_link(group: int) -> str:
    """Where this test's emulated adapter is linked."""
    return str(Path(tempfile.gettempdir()) / f"wristctl-hil-slcan-{os.getpid()}-{group}")


def sim_bus_args(group: int) -> list[str]:
    """``wristctl sim``'s bus: the shared options, or the emulated slcan adapter."""
    if BUS == "slcan":
        return ["--slcan", slcan_link(group), "--config-dir", str(slcan_config_dir())]
    return bus_args(group)


def bus_args(group: int) -> list[str]:
    """The shared bus options for this test's bus (its own multicast group)."""
    if BUS == "slcan":
        return ["--interface", "slcan", "--channel", slcan_link(group), "--config-dir",
                str(slcan_config_dir())]
    if BUS == "vcan0":
        return ["--interface", "socketcan", "--channel", "vcan0"]
    return ["--interface", "udp_multicast", "--channel", f"239.74.163.{group}"]


def pose_addr(group: int) -> str:
    return f"127.0.0.1:{5000 + group}"


@pytest.fixture
def sim_factory() -> Iterator:
    """Start ``wristctl sim`` on a fresh multicast group; every one is stopped after."""
    started: list[SimProcess] = []

    def start(*extra: str) -> tuple[SimProcess, int]:
        group = next(_GROUPS)
        sim = SimProcess([*sim_bus_args(group), "--pose-udp", pose_addr(group), "--duration",
                          "120", *extra], prefix=SIM_PRIORITY)
        started.append(sim)
        return sim, group

    yield start
    for sim in started:
        if sim.proc.poll() is None:
            sim.stop()


def short_scene(name: str, directory: Path) -> Path:
    """The built-in scene with dwells ≤ 0.3 s, at most four waypoints (and its first
    stiffness step), one cone cycle."""
    doc = yaml.safe_load(default_config_file(f"scenes/{name}.yaml").read_text())
    if "waypoints" in doc:
        kept, rest = doc["waypoints"][:4], doc["waypoints"][4:]

        def stiffens(w: dict) -> bool:
            return "stiffness_N_per_m" in w or w.get("m3_mm", 0.0) != 0.0

        if doc.get("stiffness_changes") and not any(stiffens(w) for w in kept):
            # keep the scene's first stiffness step, which it declares it makes
            kept += [w for w in rest if stiffens(w)][:1]
        doc["waypoints"] = kept
        for w in doc["waypoints"]:
            if "dwell_s" in w:
                w["dwell_s"] = min(float(w["dwell_s"]), 0.3)
    if "pattern" in doc:
        doc["pattern"]["cycles"] = 1.0
    path = directory / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc), encoding="utf-8")
    return path


# The sim process serves the virtual ODrive's endpoint table, which wristctl refuses on
# any bus but its built-in virtual wrist unless told to run without the drive watchdog
# (the in-process tests arm and read back the watchdog on every scene).
NO_DRIVE_WATCHDOG = "--no-drive-watchdog"


def wristctl(*args: str, timeout_s: float = 120.0) -> tuple[int, str, str]:
    proc = subprocess.run([*CONTROLLER_PRIORITY, sys.executable, "-m", "wristctl", *args],
                          capture_output=True, text=True, timeout=timeout_s,
                          env=SLCAN_ENV if BUS == "slcan" else None)
    return proc.returncode, proc.stdout, proc.stderr


def run_json(scene: Path, group: int, *extra: str) -> tuple[int, dict]:
    rc, out, err = wristctl("run", str(scene), *bus_args(group), "--pose-udp", pose_addr(group),
                            *RATE, "--json", NO_DRIVE_WATCHDOG, *extra)
    assert rc in (0, 1), f"wristctl run failed with {rc}: {err[-3000:]}"
    return rc, json.loads(out)


# Square (task space, both capstans) by default; the others take the same paths
# across processes (cone: motor space, streamed; loaded-wave: the sim's own mount and
# load) and run with -m slow, and every scene runs in process in tests/test_session.py.
SCENES = ["square",
          *(pytest.param(n, marks=pytest.mark.slow)
            for n in ("cone", "loaded-wave", "diagonal", "stiffen", "wave"))]


@pytest.mark.parametrize("scene", SCENES)
def test_scene_end_to_end_across_processes(scene: str, sim_factory, tmp_path: Path) -> None:
    extra = ("--scene", scene) if scene == "loaded-wave" else ()
    sim, group = sim_factory(*extra)
    rc, summary = run_json(short_scene(scene, tmp_path), group)
    log = sim.stop()
    assert rc == 0 and not summary["faults"], (summary["faults"], log)
    assert summary["final_state"] == "READY"
    # The motion capture crossed processes: the tracking error is measured as in process.
    tracking = summary["tracking_error_deg"]
    assert tracking is not None and tracking["rms"] >= 0.0
    if summary["space"] == "task":
        assert tracking["max_at_dwell"] <= 0.1
    assert "frames received" in log


FAULTS = [
    # (sim --fault, what the controller must report first, in-process campaign's detection)
    ("1.0:silence:M3", "stale feedback", "M3"),
    ("1.0:error:M1", "drive error", "DRV_FAULT"),
    ("1.0:reboot:M2", "stale feedback", "M2"),
]
# A drive error by default (the fault a frame carries across); a silent drive and a
# reboot with -m slow, here and over slcan (below); all three run in process in
# tests/test_testing_campaign.py.
UDP_FAULTS = [pytest.param(*f, id=f[0], marks=[] if f[1] == "drive error" else
                           [pytest.mark.slow]) for f in FAULTS]


def assert_drive_fault_reported(faults: list[dict], fault: str, kind: str, who: str) -> None:
    """The run reported the injected drive fault as the in-process campaign does.

    On the real clock a drive gone quiet (silenced, or rebooting for 0.5 s) is seen by
    whichever detector fires first, as when the sim is killed: stale feedback after
    0.1 s, or the following error of that drive, whose frozen feedback the moving
    setpoint leaves behind (0.15 rad at 2 rad/s: 0.075 s).  A drive that disarms on an
    error races its following error against its next heartbeat (10 Hz) the same way;
    the drive error is then reported during the controlled stop.
    """
    motor = fault.rsplit(":", 1)[-1]
    detail = faults[0]["detail"]
    following = re.fullmatch(rf"following error of {motor}: 0\.1\d* exceeds 0\.15 "
                             r"\(joint units\)", detail)
    if kind == "stale feedback":
        assert ("stale feedback" in detail and who in detail) or following, faults
    else:
        assert (kind in detail and who in detail) or following, faults
        assert any(kind in f["detail"] and who in f["detail"] for f in faults), faults


@pytest.mark.parametrize(("fault", "kind", "who"), UDP_FAULTS)
def test_drive_faults_end_in_the_in_process_safe_state(fault: str, kind: str, who: str,
                                                       sim_factory, tmp_path: Path) -> None:
    sim, group = sim_factory("--fault", fault)
    rc, summary = run_json(short_scene("diagonal", tmp_path), group)
    log = sim.stop()
    assert "injected" in log
    assert rc == 1 and summary["final_state"] == "FAULT"
    assert_drive_fault_reported(summary["faults"], fault, kind, who)
    # As in process: a controlled stop (decelerate, hold, disable), then FAULT.
    assert summary["transitions"][-1]["new"] == "FAULT"
    assert "STOPPING" in [t["new"] for t in summary["transitions"]]


def test_sim_process_killed_is_a_bus_loss_ending_in_a_safe_stop(sim_factory,
                                                                 tmp_path: Path) -> None:
    sim, group = sim_factory()
    run = subprocess.Popen([*CONTROLLER_PRIORITY, sys.executable, "-m", "wristctl", "run",
                            str(short_scene("diagonal", tmp_path)), *bus_args(group), *RATE,
                            "--json", NO_DRIVE_WATCHDOG],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        sim.wait_for("entered closed loop")
        with pytest.raises(subprocess.TimeoutExpired):
            run.wait(timeout=1.0)  # the run is streaming: kill the wrist under it
        sim.kill()
        out, err = run.communicate(timeout=60.0)
    finally:
        if run.poll() is None:
            run.kill()
            run.communicate(timeout=15.0)
    assert run.returncode == 1, err[-3000:]
    summary = json.loads(out)
    assert summary["final_state"] == "FAULT"
    # Every drive went silent at once.  On the real clock the silence is seen by one of
    # two detectors, whichever fires first: stale feedback after feedback_timeout_s
    # (0.1 s), or the following error, because the setpoint moves on while the feedback
    # is frozen: at the capstans' 2 rad/s the 0.15 rad threshold is crossed after
    # 0.075 s.  (In process, on the simulated clock, all three are named together.)
    detail = summary["faults"][0]["detail"]
    assert ("stale feedback" in detail
            or re.fullmatch(r"following error of M[12]: 0\.1\d* exceeds 0\.15 \(joint units\)",
                            detail)), detail
    assert "STOPPING" in [t["new"] for t in summary["transitions"]]


def test_bus_check_and_calibrate_zero_across_processes(sim_factory) -> None:
    sim, group = sim_factory()
    rc, out, err = wristctl("bus-check", *bus_args(group))
    assert rc == 0, err[-3000:]
    rows = [line.split() for line in out.splitlines() if line.startswith("M")]
    assert [(r[0], r[3], r[4]) for r in rows] == [(m, "yes", "IDLE") for m in ("M1", "M2", "M3")]
    rc, out, err = wristctl("calibrate", "zero", *bus_args(group), "--pose-udp", pose_addr(group),
                            "--json", NO_DRIVE_WATCHDOG)
    sim.stop()
    assert rc == 0, err[-3000:]
    result = json.loads(out)
    off = result["offsets"]
    # The nominal plant's zero is the model's: found to well inside one homing step.
    assert abs(off["M1"]["zero_offset_rad"]) < 2e-4
    assert abs(off["M2"]["zero_offset_rad"]) < 2e-4
    assert abs(off["M3"]["zero_offset_m"]) < 5e-5
    assert {c["method"] for c in result["centres"].values()} == {"pose"}


@pytest.mark.slow  # the same client in process: tests/test_*_interop.py
@pytest.mark.skipif(sys.version_info < (3, 11), reason="odrive-can needs Python >= 3.11")
def test_odrive_can_client_drives_the_wrist_across_processes(sim_factory) -> None:
    import asyncio

    import can
    from tests.odrive_can_client import check, exercise

    sim, group = sim_factory()
    kwargs = ({"interface": "socketcan", "channel": "vcan0"} if BUS == "vcan0"
              else {"interface": "udp_multicast", "channel": f"239.74.163.{group}"})
    with can.Bus(**kwargs) as client, can.Bus(**kwargs) as sdo:
        seen = asyncio.run(exercise(client, sdo))
    sim.stop()
    check(seen)


def mit_rig_motors(directory: Path) -> Path:
    """``motors.yaml`` with M1 a DAMIAO DM4310 (id 5, replies on 0x15), M2 a CubeMars
    AK80-9 (id 6) and M3 the built-in ODrive screw: the wrist on MIT drives."""
    doc = yaml.safe_load(default_config_file("motors.yaml").read_text())
    m1, _m2, m3 = doc["motors"]
    common = {"transmission": "capstan", "gear_ratio": 1.0, "sign": 1,
              "position_limits_rad": m1["position_limits_rad"], "velocity_limit_rad_s": 10.0,
              "kp_Nm_per_rad": 20.0, "kd_Nm_s_per_rad": 0.5, "feedback_timeout_s": 0.1}
    doc["motors"] = [{"name": "M1", "protocol": "mit", "node_id": 5, "host_id": 0x15,
                      "model": "DM4310", **common},
                     {"name": "M2", "protocol": "mit", "node_id": 6, "host_id": 0,
                      "model": "AK80-9", **common}, m3]
    path = directory / "mit_motors.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
    return path


@pytest.mark.slow  # the same client in process: tests/test_*_interop.py
# damiao-motor opens its bus with python-can's deprecated ``bustype`` argument.
@pytest.mark.filterwarnings("ignore:The 'bustype' argument is deprecated:DeprecationWarning")
def test_damiao_motor_client_drives_the_wrist_across_processes(sim_factory,
                                                               tmp_path: Path) -> None:
    """``damiao-motor`` (PyPI, its public API) drives M1 of a ``wristctl sim`` in another
    process: register access, enter, kp/kd position commands followed, decoded replies,
    exit, zero, and the CAN-timeout fault with the client's own recovery."""
    import can
    from damiao_motor import DaMiaoController

    sim, group = sim_factory("--motors", str(mit_rig_motors(tmp_path)))
    kwargs = ({"interface": "socketcan", "channel": "vcan0"} if BUS == "vcan0"
              else {"interface": "udp_multicast", "channel": f"239.74.163.{group}"})
    bustype = "socketcan" if BUS == "vcan0" else "udp_multicast"
    with can.Bus(**kwargs) as observer:
        ctl = DaMiaoController(channel=kwargs["channel"], bustype=bustype)
        try:
            motor = ctl.add_motor(motor_id=0x05, feedback_id=0x15, motor_type="4310")

            def replies_until(what: str, done, send=None, timeout_s: float = 10.0) -> None:
                """Send (optionally) and wait on the bus for the motor's replies, each
                bounded, until ``done()`` holds for the client's decoded state."""
                deadline = time.monotonic() + timeout_s
                while not done():
                    remaining = deadline - time.monotonic()
                    assert remaining > 0.0, f"timed out after {timeout_s} s waiting for {what}"
                    if send is not None:
                        send()
                    msg = observer.recv(timeout=min(remaining, 0.05))
                    while msg is not None and msg.arbitration_id != 0x15:
                        msg = observer.recv(timeout=min(remaining, 0.05))

            def command(p: float):
                return lambda: motor.send_cmd_mit(target_position=p, target_velocity=0.0,
                                                  stiffness=20.0, damping=0.5,
                                                  feedforward_torque=0.0)

            state = motor.get_states
            motor.ensure_control_mode("MIT")  # a register read answered across processes
            ctl.enable_all()
            replies_until("ENABLED", lambda: state().get("status") == "ENABLED", command(0.0))
            replies_until("0.3 rad", lambda: abs(state()["pos"] - 0.3) < 0.02
                          and abs(state()["vel"]) < 0.2, command(0.3))
            assert (state()["can_id"], state()["arbitration_id"]) == (5, 0x15)
            replies_until("-0.3 rad", lambda: abs(state()["pos"] + 0.3) < 0.02, command(-0.3))
            ctl.disable_all()
            replies_until("DISABLED", lambda: state().get("status") == "DISABLED",
                          command(-0.3))
            motor.set_zero_position()
            replies_until("zero", lambda: abs(state()["pos"]) < 1e-3, command(0.0))
            # Fault: the CAN timeout (written through the client) expires in the sim.
            motor.set_can_timeout(50)  # ms
            ctl.enable_all()
            replies_until("ENABLED again", lambda: state().get("status") == "ENABLED",
                          command(0.0))
            quiet_until = time.monotonic() + 0.3  # no command for 0.3 s: the timeout fires
            while (remaining := quiet_until - time.monotonic()) > 0.0:
                observer.recv(timeout=remaining)
            # The next command is answered with the fault ...
            replies_until("LOST_COMM", lambda: state()["status"] == "LOST_COMM", command(0.0))
            # ... and the client's own recovery (clear error, then enable) succeeds.
            replies_until("the recovery", lambda: state()["status"] == "ENABLED", command(0.0))
            replies_until("position after the recovery", lambda: abs(state()["pos"]) < 0.02,
                          command(0.0))
        finally:
            ctl.shutdown()
    sim.stop()


@pytest.mark.slow  # the same client in process: tests/test_*_interop.py
# The client's connection check ends with a 0.1 s sleep after the last reply, so its
# first update() finds the newest reply 0.1 s old and warns of missing data.
@pytest.mark.filterwarnings("ignore:State update requested but no data:RuntimeWarning")
def test_tmotor_can_control_drives_the_wrist_across_processes(sim_factory, tmp_path: Path,
                                                              monkeypatch) -> None:
    """``TMotorCANControl`` (PyPI, its public API) drives M2, a CubeMars AK80-9 of a
    ``wristctl sim`` in another process: the 8-byte replies its connection check needs,
    kp/kd position commands followed and decoded, zero outside motor mode, and a drive
    error injected in the sim reaching the client as its own over-current text."""
    import threading

    import can
    from TMotorCANControl.mit_can import CAN_Manager, TMotorManager_mit_can

    sim, group = sim_factory("--motors", str(mit_rig_motors(tmp_path)),
                             "--fault", "4.0:error:M2")
    kwargs = ({"interface": "socketcan", "channel": "vcan0"} if BUS == "vcan0"
              else {"interface": "udp_multicast", "channel": f"239.74.163.{group}"})

    class BusCanManager(CAN_Manager):  # its own __init__/__del__ run `sudo ip link` on can0
        def __del__(self) -> None:
            pass

    manager = object.__new__(BusCanManager)
    manager.bus = can.Bus(**kwargs)
    manager.notifier = can.Notifier(bus=manager.bus, listeners=[])
    monkeypatch.setattr(CAN_Manager, "_instance", manager)
    raised: list[BaseException] = []
    monkeypatch.setattr(threading, "excepthook", lambda args: raised.append(args.exc_value))
    observer = can.Bus(**kwargs)
    try:
        def until(what: str, done, timeout_s: float = 10.0) -> None:
            """Command (the client's update()) and wait on the bus, bounded, for the
            motor's reply each time, until ``done()`` holds for the client's state."""
            deadline = time.monotonic() + timeout_s
            while not done():
                remaining = deadline - time.monotonic()
                assert remaining > 0.0, f"timed out after {timeout_s} s waiting for {what}"
                dev.update()
                msg = observer.recv(timeout=min(remaining, 0.05))
                while msg is not None and not (msg.arbitration_id == 0 and msg.data[:1] == b"\x06"):
                    msg = observer.recv(timeout=min(remaining, 0.05))

        dev = TMotorManager_mit_can(motor_type="AK80-9", motor_ID=6, max_mosfett_temp=100)
        with dev:  # enter motor mode: ten 8-byte replies
            dev.set_impedance_gains_real_unit(K=20.0, B=0.5)
            dev.position = 0.3
            until("0.3 rad", lambda: abs(dev.position - 0.3) < 0.02)
            assert dev.error == 0
            dev.position = -0.3
            until("-0.3 rad", lambda: abs(dev.position + 0.3) < 0.02)
            # the error injected in the sim 4 s after motor mode (room for the moves above on
            # a loaded machine) reaches the client
            until("the client's listener to fail", lambda: bool(raised))
        assert "Driver board error for device: AK80-9  ID: 6" in str(raised[0])
    finally:
        manager.notifier.stop()
        manager.bus.shutdown()
        observer.shutdown()
    sim.stop()


# ------------------------------------------------------------------ slcan
# The same checks through the emulated CAN-USB adapter; few and short (each case is
# one sim and one controller process, about ten seconds on two cores).
SLCAN_SCENES = ["square",
                *(pytest.param(n, marks=pytest.mark.slow)
                  for n in ("diagonal", "cone", "stiffen", "wave", "loaded-wave"))]


@pytest.mark.parametrize("scene", SLCAN_SCENES)
def test_slcan_scene_tracks_the_dwells_as_in_process(scene: str, sim_factory,
                                                     tmp_path: Path) -> None:
    extra = ("--scene", scene) if scene == "loaded-wave" else ()
    # The palm hidden from the motion capture for 0.3 s during the first move: those
    # samples arrive flagged not tracked, are counted, and never enter the tracking.
    sim, group = sim_factory(*extra, "--occlude", "0.5:0.3")
    rc, summary = run_json(short_scene(scene, tmp_path), group)
    log = sim.stop()
    assert rc == 0 and not summary["faults"], (summary["faults"], log)
    assert summary["final_state"] == "READY"
    tracking = summary["tracking_error_deg"]
    assert tracking is not None and tracking["samples"] > 10
    if summary["space"] == "task":
        assert tracking["max_at_dwell"] <= 0.1  # the in-process bound
    # The pose stream's counts are in the summary: every occluded sample was counted
    # invalid, and the tracking used received (tracked) samples only.
    stream = summary["pose_stream"]
    occluded = re.search(r"(\d+) motion-capture samples occluded", log)
    assert occluded is not None and int(occluded[1]) > 0, log
    assert stream["invalid"] == int(occluded[1]) and stream["rejected"] == 0, stream
    assert stream["received"] >= tracking["samples"], stream
    validate_summary(summary)  # pose_stream included
    # The frames crossed the adapter: it accepted the host's and passed the drives'.
    accepted = re.search(r"(\d+) host frames accepted, (\d+) refused", log)
    assert accepted is not None and int(accepted[1]) > 100 and int(accepted[2]) == 0, log


# Over slcan the adapter unplugged (below) is the default fault; the three drive
# faults take the controller paths they take over udp_multicast (above) and run with
# -m slow.
SLCAN_FAULTS = [pytest.param(*f, id=f[0], marks=[pytest.mark.slow]) for f in FAULTS]


@pytest.mark.parametrize(("fault", "kind", "who"), SLCAN_FAULTS)
def test_slcan_drive_faults_end_in_the_in_process_safe_state(fault: str, kind: str, who: str,
                                                             sim_factory,
                                                             tmp_path: Path) -> None:
    sim, group = sim_factory("--fault", fault)
    rc, summary = run_json(short_scene("diagonal", tmp_path), group)
    log = sim.stop()
    assert "injected" in log
    assert rc == 1 and summary["final_state"] == "FAULT"
    assert_drive_fault_reported(summary["faults"], fault, kind, who)
    assert summary["transitions"][-1]["new"] == "FAULT"
    assert "STOPPING" in [t["new"] for t in summary["transitions"]]


def test_slcan_adapter_unplugged_mid_run_is_a_safe_stop_naming_the_adapter(
        sim_factory, tmp_path: Path) -> None:
    sim, group = sim_factory("--fault", "1.0:unplug")
    rc, summary = run_json(short_scene("diagonal", tmp_path), group)
    log = sim.stop()
    assert "injected unplug of the slcan adapter" in log, log
    assert rc == 1 and summary["final_state"] == "FAULT"
    first = summary["faults"][0]
    assert first["kind"] == "communication", first
    assert f"slcan adapter {slcan_link(group)}" in first["detail"], first
    assert not Path(slcan_link(group)).exists()  # the port is gone, as a pulled cable


def test_slcan_bitrate_mismatch_carries_no_traffic(sim_factory) -> None:
    sim, group = sim_factory("--bitrate", "500000")
    rc, out, err = wristctl("bus-check", *bus_args(group), "--bitrate", "1000000")
    log = sim.stop()
    assert rc != 0, out
    rows = [line.split() for line in out.splitlines() if line.startswith("M")]
    assert [r[3] for r in rows] == ["NO", "NO", "NO"], (out, err[-2000:])
    assert re.search(r"0 frames received", log), log


def test_slcan_pose_shows_the_virtual_wrists_udp_stream(sim_factory) -> None:
    """``wristctl pose --pose-udp`` on the sim's publisher: the resting palm, sampled
    at the motion capture's 60 Hz (capture times are multiples of the period)."""
    sim, group = sim_factory()
    rc, out, err = wristctl("pose", "--pose-udp", pose_addr(group), "--samples", "5", "--json")
    sim.stop()
    assert rc == 0, err[-2000:]
    samples = json.loads(out)["samples"]
    assert len(samples) == 5
    steps = [b["t_s"] - a["t_s"] for a, b in itertools.pairwise(samples)]
    assert all(abs(s - 1.0 / 60.0) < 1e-6 for s in steps), steps
    for s in samples:  # at rest: no tilt, the palm above the forearm
        assert abs(s["quaternion_wxyz"][0] - 1.0) < 1e-9
        assert 0.02 < s["position_m"][2] < 0.05


def test_slcan_run_takes_its_palm_pose_from_mocap(sim_factory, tmp_path: Path) -> None:
    """``run --mocap`` on a bus: the tracking error is measured against the mock
    backend's palm, held 20° about x, while the scene tilts the wrist's by a few
    degrees."""
    from tests.test_mocap import mock_bodies, offset_config

    pytest.importorskip("motioncapture", reason="needs wristctl[mocap]")
    sim, group = sim_factory()
    rc, out, err = wristctl("run", str(short_scene("square", tmp_path)), *bus_args(group),
                            *RATE, "--json", NO_DRIVE_WATCHDOG, "--mocap", "mock",
                            "--mocap-option",
                            f"rigid_bodies={mock_bodies()}", "--mocap-config",
                            str(offset_config(tmp_path)))
    sim.stop()
    assert rc in (0, 1), err[-3000:]
    summary = json.loads(out)
    assert rc == 0, summary["faults"]
    stream = summary["pose_stream"]
    assert stream["system"] == "mock" and stream["received"] > 0, stream
    assert stream["lost_body"] == stream["out_of_bounds"] == 0, stream
    tracking = summary["tracking_error_deg"]
    assert tracking["samples"] > 10
    assert tracking["max"] > 10.0  # against the mock's 20° palm, not the wrist's own
    validate_summary(summary)
