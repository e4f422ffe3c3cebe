"""The SDO endpoints a virtual ODrive axis serves: reads, writes and function calls
over RxSdo, answered with TxSdo as the firmware version says.

:class:`EndpointServer` is mixed into :class:`~wristctl.sim.odrive.axis.VirtualODriveAxis`;
the tables below map the endpoint paths of ``config/odrive_endpoints.json`` to the
axis' records.
"""

from __future__ import annotations

import dataclasses
import struct
from collections.abc import Callable
from enum import IntEnum
from typing import TYPE_CHECKING, Any

import can

from wristctl.canbus.odrive import ControlMode, InputMode, SdoOpcode, SdoStatus, sdo
from wristctl.canbus.odrive.endpoints import Endpoint, EndpointTable
from wristctl.sim.odrive.records import (
    AxisCounters,
    ControllerLoop,
    DriveConfig,
    finite_value,
    limit_value,
    nonnegative,
    positive,
)

if TYPE_CHECKING:
    from wristctl.sim.odrive.axis import VirtualODriveAxis


class EndpointServer:
    """SDO access to the axis' configuration and state (mixed into the virtual axis)."""

    node_id: int
    endpoints: EndpointTable
    confirms_writes: bool
    config: DriveConfig
    loop: ControllerLoop
    counters: AxisCounters
    _saved: DriveConfig
    _out: Callable[[can.Message, float], list[can.Message]]

    def _endpoint_value(self, ep: Endpoint) -> bool | int | float:
        path = ep.path.removeprefix("axis0.")
        if path in _RW_ENDPOINTS:
            record, attr, _check = _RW_ENDPOINTS[path]
            value = getattr(self.config if record == "config" else self.loop, attr)
            return int(value) if isinstance(value, IntEnum) else value
        if path not in _RO_ENDPOINTS:
            raise KeyError(ep.path)
        return _RO_ENDPOINTS[path](self)

    def _write_endpoint(self, ep: Endpoint, value: bool | int | float) -> None:
        path = ep.path.removeprefix("axis0.")
        if path not in _RW_ENDPOINTS:
            raise KeyError(ep.path)
        record, attr, check = _RW_ENDPOINTS[path]
        setattr(self.config if record == "config" else self.loop, attr, check(ep.path, value))

    def _sdo(self, req: sdo.Sdo, t: float) -> list[can.Message]:
        ep = self.endpoints.by_id.get(req.endpoint_id)
        status = SdoStatus.OK
        value = bytes(4)
        answer = True  # reads answer; writes and calls as the firmware version says
        if ep is None:
            status = SdoStatus.UNKNOWN_ENDPOINT
        elif ep.is_function:
            if req.opcode != SdoOpcode.WRITE:
                status = SdoStatus.BAD_VALUE  # a function is called, not read
            else:
                try:
                    value = self._call(ep, req.value)
                except KeyError:
                    status = SdoStatus.UNKNOWN_ENDPOINT
                except ValueError:
                    status = SdoStatus.BAD_VALUE
                answer = bool(ep.outputs) or self.confirms_writes
        elif not ep.sdo_value:
            status = SdoStatus.BAD_VALUE  # wider than an SDO frame's 4 value bytes
        elif req.opcode == SdoOpcode.READ:
            try:
                value = sdo.pack_sdo_value(self._endpoint_value(ep), ep.type)
            except KeyError:
                status = SdoStatus.UNKNOWN_ENDPOINT
        elif req.opcode == SdoOpcode.WRITE:
            if not ep.writable:
                status = SdoStatus.READ_ONLY
            else:
                try:
                    self._write_endpoint(ep, sdo.unpack_sdo_value(req.value, ep.type))
                    value = sdo.pack_sdo_value(self._endpoint_value(ep), ep.type)
                except KeyError:
                    status = SdoStatus.READ_ONLY
                except ValueError:
                    status = SdoStatus.BAD_VALUE
            answer = self.confirms_writes
        else:
            status = SdoStatus.BAD_VALUE
        if status is not SdoStatus.OK:
            self.counters.sdo_errors += 1
        elif not answer:
            return []
        return self._out(sdo.encode_tx_sdo(self.node_id, req.endpoint_id, value, status), t)

    def _call(self, ep: Endpoint, args: bytes) -> bytes:
        """Call function endpoint ``ep`` with the packed ``args``; its packed outputs.

        Raises
        ------
        KeyError
            A function the model does not implement.
        ValueError
            Arguments or outputs that do not fit the 4 value bytes.
        """
        in_fmt = "<" + "".join(sdo.SDO_TYPES[a.type][1:] for a in ep.inputs
                               if a.type in sdo.SDO_TYPES)
        if len(in_fmt) - 1 != len(ep.inputs) or struct.calcsize(in_fmt) > 4:
            raise ValueError(f"{ep.path}: arguments {ep.inputs} do not fit an SDO frame")
        values = struct.unpack_from(in_fmt, bytes(args))
        fn = _FUNCTIONS.get(ep.path)
        if fn is None:
            raise KeyError(ep.path)
        results = fn(self, *values)
        out_fmt = "<" + "".join(sdo.SDO_TYPES[a.type][1:] for a in ep.outputs)
        if struct.calcsize(out_fmt) > 4:
            raise ValueError(f"{ep.path}: outputs {ep.outputs} do not fit an SDO frame")
        return (struct.pack(out_fmt, *results[:len(ep.outputs)]) + bytes(4))[:4]

    def save_configuration(self) -> tuple[()]:
        """The ``save_configuration`` function: what a reboot restores from now on."""
        self._saved = dataclasses.replace(self.config)
        return ()


# SDO endpoints the virtual drive serves (paths of config/odrive_endpoints.json without
# "axis0."): writable ones as (record, attribute, check of the value written) ...
_RW_ENDPOINTS: dict[str, tuple[str, str, Callable[[str, Any], Any]]] = {
    "config.enable_watchdog": ("config", "enable_watchdog", lambda _w, v: bool(v)),
    "config.watchdog_timeout": ("config", "watchdog_timeout", nonnegative),
    "controller.config.pos_gain": ("config", "pos_gain", nonnegative),
    "controller.config.vel_gain": ("config", "vel_gain", nonnegative),
    "controller.config.vel_integrator_gain": ("config", "vel_integrator_gain", nonnegative),
    "controller.config.vel_limit": ("config", "velocity_limit", positive),
    "controller.config.inertia": ("config", "traj_inertia", nonnegative),
    "controller.config.vel_integrator_limit": ("config", "vel_integrator_limit", limit_value),
    "controller.config.vel_ramp_rate": ("config", "vel_ramp_rate", positive),
    "controller.config.torque_ramp_rate": ("config", "torque_ramp_rate", positive),
    "controller.config.control_mode": ("config", "control_mode", lambda _w, v: ControlMode(v)),
    "controller.config.input_mode": ("config", "input_mode", lambda _w, v: InputMode(v)),
    "config.motor.current_soft_max": ("config", "current_limit", positive),
    "trap_traj.config.vel_limit": ("config", "traj_vel_limit", positive),
    "trap_traj.config.accel_limit": ("config", "traj_accel_limit", positive),
    "trap_traj.config.decel_limit": ("config", "traj_decel_limit", positive),
    "controller.input_pos": ("loop", "input_pos", finite_value),
    "controller.input_vel": ("loop", "input_vel", finite_value),
    "controller.input_torque": ("loop", "input_torque", finite_value),
}


# ... and read-only ones as functions of the axis.
_RO_ENDPOINTS: dict[str, Callable[[VirtualODriveAxis], bool | int | float]] = {
    "config.motor.torque_constant": lambda a: a.model.torque_constant_Nm_per_A,
    "pos_vel_mapper.pos_rel": lambda a: a.position_estimate,
    "pos_vel_mapper.vel": lambda a: a.velocity_turns_s,
    "current_state": lambda a: int(a.state),
    "active_errors": lambda a: int(a.active_errors),
    "disarm_reason": lambda a: int(a.disarm_reason),
    "procedure_result": lambda a: int(a.procedure_result),
    "vbus_voltage": lambda a: a.model.bus_voltage_V,
    "ibus": lambda a: a.electrical_power_W / a.model.bus_voltage_V,
}


# ... and function endpoints as functions of the axis and the arguments.
_FUNCTIONS: dict[str, Callable[..., tuple[Any, ...]]] = {
    "save_configuration": lambda a: a.save_configuration(),
    "get_adc_voltage": lambda _a, _gpio: (0.0,),  # nothing is wired to the GPIOs
}
