"""ODrive's own examples against the virtual ODrive.

* The parameter access of ODrive's ``can_param_access.py`` (ODriveResources,
  ``examples/``): Get_Version checked against the endpoint table's ``fw_version`` and
  ``hw_version``, an RxSdo write of ``axis0.controller.config.vel_integrator_limit``,
  its read back (TxSdo), ``save_configuration`` and ``get_adc_voltage(gpio)`` with
  its argument, each step as that script does it (its ``struct`` formats, its
  ``is_rx`` filter, its flush before a read) with the project's table, on firmware
  0.6.10 (writes unconfirmed) and 0.6.11 (writes confirmed, which is why the script
  pauses after a write).
* odrive-can's velocity demo (``odrive_can.examples.velocity_control.main``), run
  unmodified for a few seconds: VELOCITY_CONTROL with VEL_RAMP, a sawtooth of
  Set_Input_Vel.

The drive is one :class:`~wristctl.sim.odrive.VirtualODriveAxis` with no load,
served in real time by a thread that reacts to every frame and sends the cyclic ones
(the drive is a pure state machine; the thread only moves frames).  Every wait is a
bounded ``recv``; the demo runs under ``asyncio.wait_for``.
"""

from __future__ import annotations

import asyncio
import dataclasses
import json
import struct
import sys
import threading
from collections.abc import Iterator

import can
import pytest

from wristctl.canbus.odrive import ControlMode, InputMode
from wristctl.canbus.odrive.endpoints import virtual_endpoints
from wristctl.clock import RealClock
from wristctl.config.motors import load_motors_config
from wristctl.paths import default_config_dir
from wristctl.sim.config import load_sim_config
from wristctl.sim.odrive import VirtualODriveAxis

OPCODE_READ, OPCODE_WRITE = 0x00, 0x01
FORMAT = {"bool": "?", "uint8": "B", "int8": "b", "uint16": "H", "int16": "h",
          "uint32": "I", "int32": "i", "uint64": "Q", "int64": "q", "float": "f"}


class DrivePump:
    """Serve one virtual ODrive on a bus handle in real time (a thread)."""

    def __init__(self, bus: can.BusABC, axis: VirtualODriveAxis) -> None:
        self.bus, self.axis = bus, axis
        self.clock = RealClock(spin_s=0.0)
        self._t0 = self.clock.now()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self.error: BaseException | None = None

    def _now(self) -> float:
        return self.clock.now() - self._t0

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                msg = self.bus.recv(timeout=0.002)
                out = self.axis.advance(self._now())
                if msg is not None:
                    out += self.axis.handle(msg, self._now())
                for m in out:
                    self.bus.send(m)
        except BaseException as exc:  # re-raised in the test thread
            self.error = exc

    def __enter__(self) -> DrivePump:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        assert not self._thread.is_alive(), "drive thread did not stop"
        if self.error is not None:
            raise self.error


def lone_drive(node_id: int, firmware: tuple[int, int, int]) -> VirtualODriveAxis:
    spec = dataclasses.replace(load_motors_config().motor("M1"), node_id=node_id)
    model = dataclasses.replace(load_sim_config().odrive, firmware_version=firmware)
    return VirtualODriveAxis(spec, model, 0.0, 0.0)


@pytest.fixture
def served(virtual_bus):
    def make(node_id: int, firmware: tuple[int, int, int]) -> Iterator:
        axis = lone_drive(node_id, firmware)
        return axis, virtual_bus(), virtual_bus()
    return make


def _await(bus: can.BusABC, arbitration_id: int, timeout_s: float = 2.0) -> can.Message:
    """The script's ``for msg in bus: if msg.is_rx and msg.arbitration_id == ...``,
    bounded."""
    deadline = RealClock().now() + timeout_s
    while (left := deadline - RealClock().now()) > 0:
        msg = bus.recv(timeout=left)
        if msg is not None and msg.is_rx and msg.arbitration_id == arbitration_id:
            return msg
    raise AssertionError(f"no frame 0x{arbitration_id:03X} within {timeout_s} s")


def _flush(bus: can.BusABC) -> None:
    while bus.recv(timeout=0) is not None:
        pass


def param_access(bus: can.BusABC, endpoint_data: dict, node_id: int,
                 confirms_writes: bool) -> dict:
    """can_param_access.py's steps; returns what it printed."""
    endpoints = endpoint_data["endpoints"]
    seen: dict = {}
    _flush(bus)
    bus.send(can.Message(arbitration_id=node_id << 5 | 0x00, data=b"", is_extended_id=False))
    msg = _await(bus, node_id << 5 | 0x00)
    _, hw_product_line, hw_version, hw_variant, fw_major, fw_minor, fw_revision, _ = \
        struct.unpack("<BBBBBBBB", msg.data)
    # The script's asserts: the table must be the drive's firmware and board.
    assert endpoint_data["fw_version"].partition("-")[0] == f"{fw_major}.{fw_minor}.{fw_revision}"
    assert endpoint_data["hw_version"] == f"{hw_product_line}.{hw_version}.{hw_variant}"

    path = "axis0.controller.config.vel_integrator_limit"
    eid, etype = endpoints[path]["id"], endpoints[path]["type"]
    bus.send(can.Message(arbitration_id=node_id << 5 | 0x04, is_extended_id=False,
                         data=struct.pack("<BHB" + FORMAT[etype], OPCODE_WRITE, eid, 0, 1.234)))
    if confirms_writes:  # what the script's pause lets pass: the write's confirmation
        conf = _await(bus, node_id << 5 | 0x05)
        seen["write_confirmation"] = struct.unpack_from("<BHB" + FORMAT[etype], conf.data)
    _flush(bus)
    bus.send(can.Message(arbitration_id=node_id << 5 | 0x04, is_extended_id=False,
                         data=struct.pack("<BHB", OPCODE_READ, eid, 0)))
    msg = _await(bus, node_id << 5 | 0x05)
    seen["read"] = struct.unpack_from("<BHB" + FORMAT[etype], msg.data)

    eid = endpoints["save_configuration"]["id"]
    bus.send(can.Message(arbitration_id=node_id << 5 | 0x04, is_extended_id=False,
                         data=struct.pack("<BHB", OPCODE_WRITE, eid, 0)))
    if confirms_writes:
        conf = _await(bus, node_id << 5 | 0x05)
        seen["save_confirmation"] = struct.unpack_from("<BHB", conf.data)

    ep = endpoints["get_adc_voltage"]
    in_format = "".join(FORMAT[a["type"]] for a in ep["inputs"])
    out_format = "".join(FORMAT[r["type"]] for r in ep["outputs"])
    _flush(bus)
    bus.send(can.Message(arbitration_id=node_id << 5 | 0x04, is_extended_id=False,
                         data=struct.pack("<BHB" + in_format, OPCODE_WRITE, ep["id"], 0, 1)))
    msg = _await(bus, node_id << 5 | 0x05)
    _, seen["adc_endpoint"], _, *seen["adc"] = struct.unpack_from("<BHB" + out_format, msg.data)
    return seen


@pytest.mark.parametrize("firmware", [(0, 6, 10), (0, 6, 11)], ids=["0.6.10", "0.6.11"])
def test_can_param_access_runs_against_the_virtual_odrive(served, firmware, tmp_path) -> None:
    table = json.loads((default_config_dir() / "odrive_endpoints.json").read_text())
    # The project's table is 0.6.10's; for the 0.6.11 drive the same ids under its
    # version (the example asserts the table's version is the drive's).
    table["fw_version"] = ".".join(map(str, firmware))
    axis, host, dev = served(0, firmware)  # the example talks to node 0
    with host, dev, DrivePump(dev, axis):
        seen = param_access(host, table, 0, confirms_writes=firmware >= (0, 6, 11))
    eps = virtual_endpoints()
    status, eid, _, value = seen["read"]
    assert (status, eid) == (0, eps["axis0.controller.config.vel_integrator_limit"].id)
    assert value == pytest.approx(1.234, rel=1e-6)  # float32 of the value written
    assert axis.config.vel_integrator_limit == pytest.approx(1.234, rel=1e-6)
    # save_configuration saved it: what a reboot restores.
    assert axis._saved.vel_integrator_limit == pytest.approx(1.234, rel=1e-6)
    assert seen["adc_endpoint"] == eps["get_adc_voltage"].id
    assert seen["adc"] == [0.0]  # nothing is wired to the virtual board's GPIOs
    if firmware >= (0, 6, 11):
        assert seen["write_confirmation"][3] == pytest.approx(1.234, rel=1e-6)
        assert seen["save_confirmation"][1] == eps["save_configuration"].id
    assert axis.counters.sdo_errors == 0 and axis.counters.malformed == 0


def test_firmware_0_6_10_answers_no_write(served) -> None:
    axis, host, dev = served(0, (0, 6, 10))
    eps = virtual_endpoints()
    ep = eps["axis0.controller.config.vel_integrator_limit"]
    with host, dev, DrivePump(dev, axis):
        host.send(can.Message(arbitration_id=0x04, is_extended_id=False,
                              data=struct.pack("<BHBf", OPCODE_WRITE, ep.id, 0, 2.0)))
        host.send(can.Message(arbitration_id=0x04, is_extended_id=False,
                              data=struct.pack("<BHB", OPCODE_READ, ep.id, 0)))
        replies = [struct.unpack_from("<BHBf", _await(host, 0x05).data)]
        host.send(can.Message(arbitration_id=0x00, data=b"", is_extended_id=False))
        _await(host, 0x00)  # answered after the read: nothing else came before it
    assert replies == [(0, ep.id, 0, 2.0)]


@pytest.mark.skipif(sys.version_info < (3, 11), reason="odrive-can needs Python >= 3.11")
def test_odrive_can_velocity_demo_runs_against_the_virtual_odrive(served, monkeypatch) -> None:
    import odrive_can.odrive
    from odrive_can.examples import velocity_control

    axis, host, dev = served(1, (0, 6, 10))  # the demo's axis 1
    feedback: list[float] = []
    monkeypatch.setattr(odrive_can.odrive, "get_can_bus", lambda: host)
    # The demo's callback sends each sample to a UDP plotting client; keep it here.
    monkeypatch.setattr(velocity_control, "feedback_callback",
                        lambda msg, _drv: feedback.append(msg.data["Vel_Estimate"]))
    run_s = 3.0
    with host, dev, DrivePump(dev, axis):
        with pytest.raises(TimeoutError):  # the demo streams until stopped
            asyncio.run(asyncio.wait_for(velocity_control.main(1), timeout=run_s))
        state_at_end = axis.state.name
    assert (axis.config.control_mode, axis.config.input_mode) == (
        ControlMode.VELOCITY_CONTROL, InputMode.VEL_RAMP)
    assert axis.axis_error == 0, axis.axis_error
    assert axis.counters.unsupported == 0 and axis.counters.malformed == 0
    # VEL_RAMP at the firmware's default 1 rev/s²: the estimate followed the ramp up
    # (the sawtooth asks more, 10 rev/s²), never faster.
    assert max(feedback) > 1.0
    assert max(feedback) <= 1.0 * run_s * 1.1
    assert state_at_end == "IDLE"  # the demo's stop() requests IDLE
