"""The setpoint stream: one frame per motor per cycle, and the bus budget it needs.

:func:`stream_schedule` lists the frames of a cycle and the drives' cyclic frames,
:func:`loop_rate_range` and :func:`check_loop_rate` turn them into the loop rates the
drives' watchdogs and ``max_bus_load`` allow, before any bus opens.
:class:`SetpointStream` is the :class:`~wristctl.canbus.driver.MotorDriver`'s part
that streams: :meth:`~SetpointStream.start_streaming` admits a rate,
:meth:`~SetpointStream.send_setpoints` sends one cycle through the motors' adapters.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING

import can
import numpy as np

from wristctl.canbus.axes import AxisAdapter, adapter_class
from wristctl.canbus.busload import FrameSpec, bus_load, max_rate_for_load
from wristctl.errors import CommunicationError, InputError

if TYPE_CHECKING:
    from wristctl.canbus.driver import DriverCounters
    from wristctl.config.motors import MotorsConfig

class BusLoadError(CommunicationError):
    """Streaming at the requested rate would load the bus above the configured limit.

    Attributes
    ----------
    load : float
        Worst-case load at ``rate_hz`` (fraction of the bus).
    limit : float
        The configured ``max_bus_load``.
    rate_hz : float
        The requested loop rate.
    max_rate_hz : float
        The highest loop rate that fits under ``limit``.
    """

    def __init__(self, load: float, limit: float, rate_hz: float, max_rate_hz: float,
                 bitrate: int) -> None:
        self.load = load
        self.limit = limit
        self.rate_hz = rate_hz
        self.max_rate_hz = max_rate_hz
        super().__init__(
            f"refusing to stream at {rate_hz:g} Hz: worst-case bus load {load:.1%} exceeds "
            f"the limit {limit:.0%} at {bitrate} bit/s; at most {math.floor(max_rate_hz):d} Hz fits"
        )


class LoopRateError(InputError):
    """A loop rate the drives or the bus cannot work at (checked before any frame is sent).

    Attributes
    ----------
    rate_hz : float
        The rate asked for.
    min_rate_hz, max_rate_hz : float
        The allowed range: the drives' watchdogs need at least ``min_rate_hz``, the
        bus load limit allows at most ``max_rate_hz``.
    """

    def __init__(self, rate_hz: float, min_rate_hz: float, max_rate_hz: float,
                 why: str) -> None:
        self.rate_hz = rate_hz
        self.min_rate_hz = min_rate_hz
        self.max_rate_hz = max_rate_hz
        super().__init__(f"loop rate {rate_hz:g} Hz: {why}; allowed: {min_rate_hz:g} .. "
                         f"{math.floor(max_rate_hz):d} Hz")


# Setpoints per watchdog window: one late cycle must not disarm a drive.
_CYCLES_PER_WATCHDOG = 2


def stream_schedule(config: MotorsConfig) -> tuple[list[FrameSpec], list[tuple[float, FrameSpec]]]:
    """Frames per control cycle and cyclic background frames ``(rate_hz, frame)``.

    Pure: the bus budget of streaming to ``config``'s motors, known before any bus opens.
    """
    per_cycle: list[FrameSpec] = []
    background: list[tuple[float, FrameSpec]] = []
    for m in config.motors:
        adapter = adapter_class(m)
        per_cycle.extend(adapter.cycle_frames(m))
        background.extend(adapter.background_frames(m))
    return per_cycle, background


def loop_rate_range(config: MotorsConfig) -> tuple[float, float]:
    """The loop rates [Hz] streaming to ``config``'s motors can run at.

    Returns
    -------
    min_rate_hz : float
        ``2 / watchdog_timeout_s`` of the strictest drive (0 when no drive has a
        watchdog): two setpoints per watchdog window.
    max_rate_hz : float
        The highest rate whose worst-case bus load stays within ``max_bus_load``.
    """
    frames, background = stream_schedule(config)
    high = max_rate_for_load(frames, config.bitrate_bit_s, config.max_bus_load,
                             background=background)
    watchdogs = [m.watchdog_timeout_s for m in config.motors if m.watchdog_timeout_s > 0.0]
    low = _CYCLES_PER_WATCHDOG / min(watchdogs) if watchdogs else 0.0
    return low, high


def check_loop_rate(config: MotorsConfig, rate_hz: float) -> float:
    """Refuse a loop rate before anything is sent; returns the worst-case bus load.

    Raises
    ------
    LoopRateError
        ``rate_hz`` is not finite and positive, too slow for a drive's watchdog, or
        loads the bus above ``max_bus_load``; the message gives the allowed range.
    """
    r = float(rate_hz)
    low, high = loop_rate_range(config)
    if not (math.isfinite(r) and r > 0.0):
        raise LoopRateError(r, low, high, "must be a finite number > 0")
    frames, background = stream_schedule(config)
    load = bus_load(r, frames, config.bitrate_bit_s, background=background)
    if load > config.max_bus_load:
        raise LoopRateError(
            r, low, high, f"worst-case bus load {load:.1%} exceeds max_bus_load "
            f"{config.max_bus_load:.0%} at {config.bitrate_bit_s} bit/s ({config.source})")
    if r < low:
        strict = min((m for m in config.motors if m.watchdog_timeout_s > 0.0),
                     key=lambda m: m.watchdog_timeout_s)
        window = strict.watchdog_timeout_s
        raise LoopRateError(
            r, low, high, f"{strict.name}'s watchdog_timeout_s {window:g} s needs a setpoint "
            f"at least every {window / _CYCLES_PER_WATCHDOG:g} s ({config.source})")
    return load


class SetpointStream:
    """Streaming setpoints: the part of :class:`~wristctl.canbus.driver.MotorDriver`
    that admits a loop rate and sends one cycle (mixed into it; it uses the driver's
    bus, adapters and counters)."""

    config: MotorsConfig
    names: tuple[str, ...]
    _bus: can.BusABC
    _axis_list: tuple[AxisAdapter, ...]
    _counters: DriverCounters
    _stream_rate_hz: float | None
    _zeros: list[float]
    _shape: tuple[int]
    _resend: Callable[[can.Message, str, can.CanError], None]

    def bus_load(self, rate_hz: float) -> float:
        """Worst-case bus load when streaming at ``rate_hz`` (fraction of the bus)."""
        frames, background = stream_schedule(self.config)
        return bus_load(rate_hz, frames, self.config.bitrate_bit_s, background=background)

    def max_rate_hz(self) -> float:
        """The highest loop rate whose worst-case load stays within ``max_bus_load``."""
        frames, background = stream_schedule(self.config)
        return max_rate_for_load(frames, self.config.bitrate_bit_s, self.config.max_bus_load,
                                 background=background)

    def start_streaming(self, rate_hz: float) -> float:
        """Allow :meth:`send_setpoints` at ``rate_hz`` if the bus can carry it.

        Returns
        -------
        float
            The worst-case bus load at ``rate_hz``.

        Raises
        ------
        BusLoadError
            The load exceeds ``max_bus_load``; the message states the load and the
            highest rate that fits.
        """
        r = float(rate_hz)
        if not (math.isfinite(r) and r > 0.0):
            raise ValueError(f"rate_hz must be finite and > 0, got {rate_hz!r}")
        load = self.bus_load(r)
        if load > self.config.max_bus_load:
            raise BusLoadError(load, self.config.max_bus_load, r, self.max_rate_hz(),
                               self.config.bitrate_bit_s)
        self._stream_rate_hz = r
        return load

    def _values(self, values: Mapping[str, float] | Sequence[float] | None,
                what: str) -> list[float]:
        """One finite float per motor, in configuration order."""
        if values is None:
            return self._zeros
        if type(values) is np.ndarray and values.shape == self._shape:
            # The control tick's path: plain floats, scalar finiteness checks.
            out = values.tolist()
            if not all(map(math.isfinite, out)):
                bad = [n for n, v in zip(self.names, out, strict=True) if not math.isfinite(v)]
                raise ValueError(f"{what} of {bad} must be finite, got {out}")
            return out
        d = self._per_motor(values, what)
        return [d[n] for n in self.names]

    def _per_motor(self, values: Mapping[str, float] | Sequence[float],
                   what: str) -> dict[str, float]:
        if isinstance(values, Mapping):
            unknown = set(values) - set(self.names)
            missing = set(self.names) - set(values)
            if unknown or missing:
                raise ValueError(
                    f"{what}: expected one value per motor {list(self.names)}; "
                    f"unknown {sorted(unknown)}, missing {sorted(missing)}"
                )
            items = {n: values[n] for n in self.names}
        else:
            seq = list(values)
            if len(seq) != len(self.names):
                raise ValueError(
                    f"{what}: expected {len(self.names)} values (order {list(self.names)}), "
                    f"got {len(seq)}"
                )
            items = dict(zip(self.names, seq, strict=True))
        out = {}
        for n, v in items.items():
            x = float(v)
            if not math.isfinite(x):
                raise ValueError(f"{what} of {n} must be finite, got {x}")
            out[n] = x
        return out

    def send_setpoints(
        self,
        positions: Mapping[str, float] | Sequence[float],
        velocities: Mapping[str, float] | Sequence[float] | None = None,
        efforts: Mapping[str, float] | Sequence[float] | None = None,
    ) -> dict[str, tuple[str, ...]]:
        """Send one cycle of setpoints, in joint units.

        Parameters
        ----------
        positions : mapping name -> float, or sequence in configuration order
            Joint positions [rad at the capstan, m of nut travel].
        velocities : same shape, optional
            Velocity feed-forward [rad/s, m/s]; default 0.
        efforts : same shape, optional
            Effort feed-forward [N·m at the capstan, N on the nut]; default 0.

        Returns
        -------
        dict str -> tuple of str
            Per MIT motor, the command fields that were clamped (also counted in
            :attr:`counters`); empty when nothing was clamped.

        Raises
        ------
        RuntimeError
            :meth:`start_streaming` has not accepted a rate.
        ValueError
            A value is not finite, outside the motor's position or velocity limit, or
            overflows a fixed-point field.  Nothing is sent then.
        CommunicationError
            A frame could not be sent within the retry budget.
        """
        if self._stream_rate_hz is None:
            raise RuntimeError("call start_streaming(rate_hz) before send_setpoints()")
        pos = self._values(positions, "positions")
        vel = self._values(velocities, "velocities")
        eff = self._values(efforts, "efforts")
        frames: list[can.Message] = []
        clamps: dict[str, tuple[str, ...]] = {}
        nudges: list[tuple[str, str]] = []
        for axis, p, v, e in zip(self._axis_list, pos, vel, eff):  # noqa: B905 (same length)
            msg, clamped, nudged = axis.setpoint(p, v, e)
            if clamped:
                clamps[axis.spec.name] = clamped
            if nudged:
                nudges.extend((axis.spec.name, f) for f in nudged)
            frames.append(msg)
        if clamps or nudges:
            self._count_mit(clamps, nudges)
        send, timeout = self._bus.send, self.config.send_timeout_s
        for msg, axis in zip(frames, self._axis_list):  # noqa: B905 (same length)
            try:  # _send's first attempt, inlined
                send(msg, timeout=timeout)
            except (can.CanOperationError, can.CanTimeoutError) as exc:
                self._resend(msg, axis.setpoint_what, exc)
        return clamps

    def _count_mit(self, clamps: dict[str, tuple[str, ...]],
                   nudges: list[tuple[str, str]]) -> None:
        counters = self._counters
        for name, fields in clamps.items():
            for f in fields:
                key = (name, f)
                counters.mit_clamps[key] = counters.mit_clamps.get(key, 0) + 1
        for key in nudges:
            counters.mit_nudges[key] = counters.mit_nudges.get(key, 0) + 1
