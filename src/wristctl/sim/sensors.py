"""What the drives' sensors do to the feedback they report: encoder counts, Iq noise.

The virtual axes model a perfect rotor position and a clean current; a real drive
reports its position in whole encoder counts and its measured Iq with noise.  A
:class:`SensorLayer` rewrites the feedback frames a virtual ODrive sends
(Get_Encoder_Estimates, Get_Iq) on their way to the bus, so the drive models stay
exact and the host sees what a rig's drive would send.  Configured by ``sensors:``
in ``sim.yaml``; each effect is off at zero.

MIT-protocol replies already carry their position as a 16-bit integer over the
motor's range (quantised by the codec itself), so the layer leaves them alone.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import can
import numpy as np

from wristctl.canbus import odrive
from wristctl.canbus.odrive import feedback, layout
from wristctl.config._schema import Where, as_float, as_int, as_mapping


@dataclass(frozen=True)
class SensorSpec:
    """Drive sensor effects (``sensors:`` in ``sim.yaml``).

    Attributes
    ----------
    encoder_counts_per_rev : int
        Reported position is a whole number of counts of ``1/this`` rev (0 = exact).
    iq_noise_std_A : float
        Gaussian noise on the reported measured Iq [A] (0 = exact).
    seed : int
        Seed of the noise generator.
    """

    encoder_counts_per_rev: int = 0
    iq_noise_std_A: float = 0.0
    seed: int = 0

    @property
    def active(self) -> bool:
        """True if any feedback is altered."""
        return self.encoder_counts_per_rev > 0 or self.iq_noise_std_A > 0.0


def parse_sensors(data: Any, where: Where) -> SensorSpec:
    """Validate a ``sensors:`` section (every key optional, off when absent)."""
    doc = as_mapping(data, where, optional=("encoder_counts_per_rev", "iq_noise_std_A", "seed"))
    return SensorSpec(
        encoder_counts_per_rev=as_int(doc.get("encoder_counts_per_rev", 0),
                                      where.key("encoder_counts_per_rev"), low=0,
                                      high=1 << 24),
        iq_noise_std_A=as_float(doc.get("iq_noise_std_A", 0.0), where.key("iq_noise_std_A"),
                                nonnegative=True, high=5.0),
        seed=as_int(doc.get("seed", 0), where.key("seed"), low=0),
    )


def quantise_turns(position_rev: float, counts_per_rev: int) -> float:
    """``position_rev`` [rev] rounded to whole counts (unchanged when ``counts_per_rev`` is 0)."""
    if counts_per_rev <= 0:
        return float(position_rev)
    return math.floor(position_rev * counts_per_rev + 0.5) / counts_per_rev


class SensorLayer:
    """Rewrites the feedback frames of virtual ODrive axes (see module docstring).

    Parameters
    ----------
    spec : SensorSpec
    node_ids : iterable of int
        The ODrive axes whose frames it rewrites (other frames pass unchanged).
    """

    def __init__(self, spec: SensorSpec, node_ids: Iterable[int]) -> None:
        self.spec = spec
        self._active = spec.active  # (the spec is frozen; asked for every frame sent)
        self.node_ids = frozenset(int(n) for n in node_ids)
        self._rng = np.random.default_rng(spec.seed)

    def apply(self, msg: can.Message) -> can.Message:
        """The frame as the drive's sensors would report it (a new one if altered)."""
        if not self._active or msg.is_extended_id or msg.is_remote_frame:
            return msg
        if msg.arbitration_id >> layout.CMD_ID_BITS not in self.node_ids:
            return msg
        cmd = msg.arbitration_id & layout.CMD_ID_MASK
        if cmd == odrive.Command.GET_ENCODER_ESTIMATES and self.spec.encoder_counts_per_rev:
            est = feedback.decode_encoder_estimates(msg)
            out = feedback.encode_encoder_estimates(
                est.node_id, quantise_turns(est.position_rev, self.spec.encoder_counts_per_rev),
                est.velocity_rev_s)
        elif cmd == odrive.Command.GET_IQ and self.spec.iq_noise_std_A > 0.0:
            iq = feedback.decode_iq(msg)
            out = feedback.encode_iq(iq.node_id, iq.iq_setpoint_A,
                                   iq.iq_measured_A + float(self._rng.normal(
                                       0.0, self.spec.iq_noise_std_A)))
        else:
            return msg
        out.timestamp = msg.timestamp
        return out
