"""The motor model of a virtual ODrive axis: the firmware's control cascade in each
control and input mode, the rotor's integration, power and heating.

:class:`MotorCascade` is mixed into :class:`~wristctl.sim.odrive.axis.VirtualODriveAxis`,
whose state it steps (see that module for what is modelled).
"""

from __future__ import annotations

import array
import math
from collections.abc import Callable

from wristctl.canbus.odrive import AxisError, AxisState, ControlMode, InputMode
from wristctl.sim.config import ODriveModelSpec
from wristctl.sim.odrive.records import ControllerLoop, DriveConfig

# Members the stepping compares against at every sub-step and frame (looking an enum
# member up on its class costs as much as a dozen float operations on Python 3.11).
_CLOSED_LOOP = AxisState.CLOSED_LOOP_CONTROL


_POSITION_CONTROL = ControlMode.POSITION_CONTROL


_PASSTHROUGH = InputMode.PASSTHROUGH


# Heating steps queued before they are applied anyway: bounds the queue's memory (two
# doubles a step, 1 MiB per drive).  A streaming host reads no temperature, so a run
# with less than about 100 s of motion at 500 Hz (~620 steps per simulated second in
# square) never applies it.
_HEAT_QUEUE_MAX = 1 << 16


# Pos filter bandwidth of the firmware's POS_FILTER input mode [rad/s] (its default).
_POS_FILTER_BANDWIDTH = 2.0 * math.pi * 2.0


class MotorCascade:
    """The rotor and the firmware's cascade (mixed into the virtual axis)."""

    model: ODriveModelSpec
    config: DriveConfig
    loop: ControllerLoop
    state: AxisState
    _state: AxisState  # what the state property reads, without its call
    position_turns: float
    velocity_turns_s: float
    load_torque_Nm: float
    torque_Nm: float
    encoder_offset_turns: float
    trajectory_done: bool
    position_estimate: float
    _t: float
    _heat_dt: array.array[float]
    _heat_torque: array.array[float]
    _heat_k: dict[float, float]
    _motor_temperature_C: float
    _fet_temperature_C: float
    _fault: Callable[[AxisError], None]
    #: The model's constants every integration reads: (2π·J [kg·m²], the longest
    #: sub-step [s], the viscous friction [N·m per rev/s], Kt [N·m/A], the overspeed
    #: tolerance), set once by :meth:`_rotor_constants` (the model is frozen).
    _rotor: tuple[float, float, float, float, float]

    def _rotor_constants(self) -> None:
        m = self.model
        self._rotor = (2.0 * math.pi * m.rotor_inertia_kg_m2, m.max_step_s,
                       m.viscous_friction_Nm_per_rev_s, m.torque_constant_Nm_per_A,
                       m.overspeed_tolerance)

    @property
    def motor_temperature_C(self) -> float:
        """Motor temperature [°C] (first-order heating by the copper loss)."""
        if self._heat_dt:
            self._apply_heat()
        return self._motor_temperature_C

    @motor_temperature_C.setter
    def motor_temperature_C(self, value: float) -> None:
        self._apply_heat()
        self._motor_temperature_C = value

    @property
    def fet_temperature_C(self) -> float:
        """Inverter (FET) temperature [°C]."""
        if self._heat_dt:
            self._apply_heat()
        return self._fet_temperature_C

    @fet_temperature_C.setter
    def fet_temperature_C(self, value: float) -> None:
        self._apply_heat()
        self._fet_temperature_C = value

    @property
    def torque_limit_Nm(self) -> float:
        """Torque the current limit allows [N·m]."""
        return self.model.torque_constant_Nm_per_A * self.config.current_limit

    @property
    def iq_A(self) -> float:
        """Quadrature current [A] (the current loop is ideal: τ / Kt)."""
        return self.torque_Nm / self.model.torque_constant_Nm_per_A

    @property
    def mechanical_power_W(self) -> float:
        """τ·ω at the rotor [W]."""
        return self.torque_Nm * 2.0 * math.pi * self.velocity_turns_s

    @property
    def copper_loss_W(self) -> float:
        """1.5·R·Iq² [W]."""
        return 1.5 * self.model.phase_resistance_ohm * self.iq_A ** 2

    @property
    def electrical_power_W(self) -> float:
        """Power drawn from the DC bus [W]: mechanical plus copper loss."""
        return self.mechanical_power_W + self.copper_loss_W

    def _integrate(self, t_end: float) -> None:
        """Advance the rotor from the axis's time to ``t_end`` [s] in sub-steps of at
        most ``max_step_s``.

        The cascade of :meth:`_control` is written out inline for the PASSTHROUGH input
        mode (the one a streaming host uses): the same operations in the same order,
        without two method calls and a dozen attribute look-ups per sub-step.
        """
        two_pi_j, h_max, b, _kt, tolerance = self._rotor
        t = self._t
        dt = t_end - t
        if not dt <= 0.0:  # the step's heating, queued (see motor_temperature_C)
            steps = self._heat_dt
            steps.append(dt)
            self._heat_torque.append(self.torque_Nm)
            if len(steps) >= _HEAT_QUEUE_MAX:
                self._apply_heat()
        closed = self._state is _CLOSED_LOOP
        if not closed and self.velocity_turns_s == 0.0:
            self.torque_Nm = 0.0  # a disarmed rotor at rest stays at rest
            return
        loop, cfg = self.loop, self.config
        derived = cfg.cascade
        if derived is None:
            derived = self._derive(cfg)
        if closed and derived[0]:
            (_, pos_gain, vel_gain, ki, vlim, neg_vlim, ilim, neg_ilim, limit, neg_limit,
             overspeed, neg_overspeed) = derived
            pos_sp = loop.pos_setpoint = loop.input_pos
            vel_sp = loop.vel_setpoint = loop.input_vel
            tau_sp = loop.torque_setpoint = loop.input_torque
            load, offset = self.load_torque_Nm, self.encoder_offset_turns
            pos, vel, integ = self.position_turns, self.velocity_turns_s, loop.integrator
            tau = self.torque_Nm
            while t < t_end:
                h = t_end - t
                h = h if h < h_max else h_max  # = min(h_max, t_end - t)
                v_cmd = pos_gain * (pos_sp - (pos - offset))
                v_cmd += vel_sp
                v_cmd = v_cmd if v_cmd < vlim else vlim  # = max(-vlim, min(vlim, v_cmd))
                v_cmd = v_cmd if v_cmd > neg_vlim else neg_vlim
                v_err = v_cmd - vel
                tau = vel_gain * v_err + integ + tau_sp
                if tau > limit or tau < neg_limit:  # = abs(tau) > limit
                    tau = math.copysign(limit, tau)
                else:
                    integ += ki * v_err * h
                    if integ > ilim or integ < neg_ilim:  # = abs(integ) > ilim
                        integ = math.copysign(ilim, integ)
                vel += (tau - load - b * vel) / two_pi_j * h
                if vel > overspeed or vel < neg_overspeed:  # = abs(vel) > overspeed
                    # Disarm; the remaining sub-steps are the disarmed rotor's.
                    self.position_turns, self.velocity_turns_s = pos, vel
                    self.torque_Nm, loop.integrator = tau, integ
                    self._fault(AxisError.VELOCITY_LIMIT_VIOLATION)
                    pos += vel * h
                    t += h
                    self.position_turns = pos
                    self._integrate_disarmed(t, t_end)
                    return
                pos += vel * h
                t += h
            self.position_turns, self.velocity_turns_s = pos, vel
            self.torque_Nm, loop.integrator = tau, integ
            return
        while t < t_end:
            h = min(h_max, t_end - t)
            if self._state is _CLOSED_LOOP:
                tau = self._control(h)
                acc = (tau - self.load_torque_Nm - b * self.velocity_turns_s) / two_pi_j
                self.velocity_turns_s += acc * h
                if (tolerance > 0.0 and abs(self.velocity_turns_s)
                        > tolerance * self.config.velocity_limit):
                    self._fault(AxisError.VELOCITY_LIMIT_VIOLATION)
            else:
                self._coast(h, two_pi_j)
            self.position_turns += self.velocity_turns_s * h
            t += h

    def _derive(self, cfg: DriveConfig) -> tuple:
        """What :meth:`_integrate` reads of ``cfg``, kept on it until a field changes:
        (PASSTHROUGH position control?, pos_gain, vel_gain, vel_integrator_gain, the
        velocity limit [rev/s], the integrator limit, the torque limit [N·m] and the
        overspeed threshold [rev/s], each followed by its negative)."""
        tolerance, kt = self._rotor[4], self._rotor[3]
        vlim, ilim = cfg.velocity_limit, cfg.vel_integrator_limit
        limit = kt * cfg.current_limit
        overspeed = tolerance * vlim if tolerance > 0.0 else math.inf
        derived = (cfg.input_mode == _PASSTHROUGH and cfg.control_mode == _POSITION_CONTROL,
                   cfg.pos_gain, cfg.vel_gain, cfg.vel_integrator_gain, vlim, -vlim,
                   ilim, -ilim, limit, -limit, overspeed, -overspeed)
        cfg.cascade = derived
        return derived

    def _integrate_disarmed(self, t: float, t_end: float) -> None:
        """The disarmed rotor's sub-steps from ``t`` to ``t_end`` [s]."""
        two_pi_j, h_max = self._rotor[:2]
        while t < t_end:
            h = min(h_max, t_end - t)
            self._coast(h, two_pi_j)
            self.position_turns += self.velocity_turns_s * h
            t += h

    def _coast(self, h: float, two_pi_j: float) -> None:
        """One disarmed sub-step: Coulomb friction decelerates the rotor to rest."""
        self.torque_Nm = 0.0
        dv = self.model.coulomb_friction_Nm / two_pi_j * h
        v = self.velocity_turns_s
        self.velocity_turns_s = 0.0 if abs(v) <= dv else v - math.copysign(dv, v)

    def _apply_heat(self) -> None:
        """Apply the queued heating steps in order and empty the queue: the first-order
        heating of motor and inverter by the copper loss of each step's torque."""
        steps = self._heat_dt
        if not steps:
            return
        m = self.model
        cache = self._heat_k
        tau_th = m.thermal_time_constant_s
        r, kt, amb = m.phase_resistance_ohm, m.torque_constant_Nm_per_A, m.ambient_temperature_C
        r_motor, r_fet = m.motor_thermal_resistance_K_per_W, m.fet_thermal_resistance_K_per_W
        motor, fet = self._motor_temperature_C, self._fet_temperature_C
        for dt, torque in zip(steps, self._heat_torque):  # noqa: B905 (same length)
            k = cache.get(dt)
            if k is None:
                if len(cache) > 64:
                    cache.clear()
                k = cache[dt] = 1.0 - math.exp(-dt / tau_th)
            loss = 1.5 * r * (torque / kt) ** 2
            motor = motor + k * (amb + r_motor * loss - motor)
            fet = fet + k * (amb + r_fet * loss - fet)
        self._motor_temperature_C, self._fet_temperature_C = motor, fet
        del steps[:]
        del self._heat_torque[:]

    def _control(self, h: float) -> float:
        loop, cfg = self.loop, self.config
        self._update_setpoint(h)
        limit = self.torque_limit_Nm
        vlim = cfg.velocity_limit
        if cfg.control_mode == ControlMode.TORQUE_CONTROL:
            # The firmware's torque mode with its velocity limit: the torque is cut
            # back to what the velocity gain allows near ±vel_limit.
            vel = self.velocity_turns_s
            t_max = (vlim - vel) * cfg.vel_gain
            t_min = (-vlim - vel) * cfg.vel_gain
            tau = max(t_min, min(t_max, loop.torque_setpoint))
            tau = max(-limit, min(limit, tau))
            self.torque_Nm = tau
            return tau
        v_cmd = loop.vel_setpoint
        if cfg.control_mode == _POSITION_CONTROL:
            v_cmd += cfg.pos_gain * (loop.pos_setpoint - self.position_estimate)
        v_cmd = max(-vlim, min(vlim, v_cmd))
        v_err = v_cmd - self.velocity_turns_s
        tau = cfg.vel_gain * v_err + loop.integrator + loop.torque_setpoint
        if abs(tau) > limit:
            tau = math.copysign(limit, tau)
        else:
            integ = loop.integrator + cfg.vel_integrator_gain * v_err * h
            ilim = cfg.vel_integrator_limit
            loop.integrator = max(-ilim, min(ilim, integ))
        self.torque_Nm = tau
        return tau

    def _update_setpoint(self, h: float) -> None:
        loop, cfg = self.loop, self.config
        mode = cfg.input_mode
        if mode == InputMode.TRAP_TRAJ:
            # A bang-bang tracker with the trajectory limits (acceleration while the
            # speed grows, deceleration while it falls): the firmware planner's
            # trapezoid for a target that does not change mid-move, with its torque
            # feed-forward inertia · acceleration (input_torque is not used).
            vmax, amax, dmax = cfg.traj_vel_limit, cfg.traj_accel_limit, cfg.traj_decel_limit
            err = loop.input_pos - loop.pos_setpoint
            v = loop.vel_setpoint
            if abs(err) <= dmax * h * h and abs(v) <= dmax * h:
                loop.pos_setpoint, loop.vel_setpoint = loop.input_pos, 0.0
                loop.torque_setpoint = 0.0
                self.trajectory_done = True
            else:
                v_des = math.copysign(min(vmax, math.sqrt(2.0 * dmax * abs(err))), err)
                rate = amax if (v_des * v >= 0.0 and abs(v_des) > abs(v)) else dmax
                dv = max(-rate * h, min(rate * h, v_des - v))
                loop.pos_setpoint += (v + dv) * h
                loop.vel_setpoint = v + dv
                loop.torque_setpoint = cfg.traj_inertia * dv / h
        elif mode == InputMode.POS_FILTER:
            # Second-order critically damped filter, the firmware's POS_FILTER.
            bw = _POS_FILTER_BANDWIDTH
            acc = bw * bw * (loop.input_pos - loop.pos_setpoint) - 2.0 * bw * loop.vel_setpoint
            loop.vel_setpoint += acc * h
            loop.pos_setpoint += loop.vel_setpoint * h
            loop.torque_setpoint = loop.input_torque
        elif mode == InputMode.VEL_RAMP:
            step = cfg.vel_ramp_rate * h
            loop.vel_setpoint += max(-step, min(step, loop.input_vel - loop.vel_setpoint))
            loop.pos_setpoint = self.position_estimate
            loop.torque_setpoint = loop.input_torque
        elif mode == InputMode.TORQUE_RAMP:
            step = cfg.torque_ramp_rate * h
            loop.torque_setpoint += max(-step, min(step, loop.input_torque - loop.torque_setpoint))
            loop.pos_setpoint, loop.vel_setpoint = self.position_estimate, 0.0
        else:
            loop.pos_setpoint, loop.vel_setpoint = loop.input_pos, loop.input_vel
            loop.torque_setpoint = loop.input_torque
            if cfg.control_mode != _POSITION_CONTROL:
                loop.pos_setpoint = self.position_estimate
