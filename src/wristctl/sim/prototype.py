"""The virtual prototype: rig physics the controller's statics model does not have.

The paper's prototype did not behave like its model (section 5.2 and the discussion
after it): the printed frame deforms as tendon tension rises, tendons stick in their
guides with no per-tendon tension control, springs and nodes are not as drawn.  The
``rig:`` section of ``sim.yaml`` (or a ``--plant`` preset such as
``config/plants/prototype.yaml``) switches these effects on; each is off at zero, and
with every effect off :class:`PrototypePlant` is :class:`~wristctl.sim.plant.WristPlant`
exactly.  The controller's model never reads any of it.

Effects (all relative to the mechanism the plant is built from, so that a preset
carries over when ``wrist.yaml`` changes):

* **Frame compliance.**  Tendon ``t``'s path between its forearm guide and the palm
  shortens as the frame deflects under tension, which lengthens the tendon's
  effective rest length by
  ``δ_t = (f_tendon · T_t + f_shared · ΣT) / k_t``  [m],
  with ``k_t`` the tendon's stiffness and ``f_*`` dimensionless fractions of its
  compliance: ``f_tendon`` is each guide's own deflection, ``f_shared`` the frame
  (and pulley carriage) that all four tendons load together.  Solved as a fixed point
  with the equilibrium.
* **Capstan / guide friction.**  Between the capstan and the palm each tendon wraps
  guides and pulleys through ``φ`` [rad] with friction coefficient ``μ``.  By the
  capstan equation the capstan-side tension ``T_c`` and palm-side tension ``T`` may
  differ by the factor ``e^{±μφ}`` without slipping.  The capstan-side segment (stiffness
  ``k_seg = ratio · k_t``) strains by ``T_c − T = k_seg · (r_p − r_c)``, where ``r_c``
  is the rest length the motors command and ``r_p`` the one the palm side has; so
  ``r_p`` sticks while ``r_c − T(1 − e^{−μφ})/k_seg ≤ r_p ≤ r_c + T(e^{μφ} − 1)/k_seg``
  and slides with the edge of that band otherwise: a play operator whose width grows
  with tension (stick–slip hysteresis between each antagonistic pair, and motion
  retarded most where the taut tendon is tightest, near the limits).  The motors
  feel ``T_c``.
* **Scatter.**  Each spring's and tendon's stiffness times ``1 + σ·N(0, 1)``; each
  palm and forearm node moved by ``N(0, σ_m)`` per axis; each motor's transmission
  gain (effective capstan radius with the rope wound on it, screw lead and pulleys)
  times ``1 + σ_g·N(0, 1)``, and its zero (where the incremental encoders read 0 at
  power-on, against the neutral the rest lengths assume) shifted by ``N(0, σ_z)``;
  seeded.

Not modelled: tendon creep (no number for the prototype's rope in the paper, and
UHMWPE creep over a few minutes at a few newtons is far below the other effects),
the ring joints that slide at the nodes, dynamics of the palm.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristctl.config._schema import Where, as_float, as_int, as_mapping
from wristctl.config.wrist import WristConfig, parse_wrist_config
from wristctl.sim.plant import WristPlant
from wristctl.statics import EquilibriumResult, WristModel

FloatArray = NDArray[np.float64]

#: Fixed-point iterations of compliance × friction × equilibrium before giving up.
_MAX_ITERATIONS = 40
#: Converged when no effective rest length changes by more than this [m].
_TOLERANCE_M = 1e-9


@dataclass(frozen=True)
class ComplianceSpec:
    """Frame compliance (``rig.frame_compliance``), fractions of ``1/k_t`` [1]."""

    tendon_fraction: float = 0.0
    shared_fraction: float = 0.0

    @property
    def active(self) -> bool:
        """True if any coefficient is non-zero."""
        return self.tendon_fraction > 0.0 or self.shared_fraction > 0.0


@dataclass(frozen=True)
class FrictionSpec:
    """Capstan / guide friction (``rig.friction``).

    Attributes
    ----------
    coefficient : float
        Friction coefficient μ of rope on guide and pulley [1].
    wrap_angle_rad : float
        Total wrap φ of each tendon over guides and pulleys [rad].
    segment_stiffness_ratio : float
        Stiffness of the capstan-side segment over the tendon's stiffness [1].
    """

    coefficient: float = 0.0
    wrap_angle_rad: float = 0.0
    segment_stiffness_ratio: float = 1.0

    @property
    def active(self) -> bool:
        """True if the tendons can stick."""
        return self.coefficient * self.wrap_angle_rad > 0.0


@dataclass(frozen=True)
class ScatterSpec:
    """Manufacturing scatter (``rig.scatter``), drawn once from ``seed``.

    Attributes
    ----------
    spring_stiffness_fraction, tendon_stiffness_fraction : float
        Standard deviation of each element's stiffness over its nominal [1].
    node_position_std_m : float
        Standard deviation of each palm / forearm node position, per axis [m].
    gain_fraction : float
        Standard deviation of each motor's transmission gain over nominal [1].
    capstan_zero_std_rad, screw_zero_std_m : float
        Standard deviation of each motor's zero offset [rad at the capstan, m of nut].
    seed : int
    """

    spring_stiffness_fraction: float = 0.0
    tendon_stiffness_fraction: float = 0.0
    node_position_std_m: float = 0.0
    gain_fraction: float = 0.0
    capstan_zero_std_rad: float = 0.0
    screw_zero_std_m: float = 0.0
    seed: int = 0

    @property
    def active(self) -> bool:
        """True if anything is scattered."""
        return (self.spring_stiffness_fraction > 0.0 or self.tendon_stiffness_fraction > 0.0
                or self.node_position_std_m > 0.0 or self.gain_fraction > 0.0
                or self.capstan_zero_std_rad > 0.0 or self.screw_zero_std_m > 0.0)


@dataclass(frozen=True)
class RigSpec:
    """All rig effects (``rig:`` in ``sim.yaml``); every one off by default."""

    frame_compliance: ComplianceSpec = field(default_factory=ComplianceSpec)
    friction: FrictionSpec = field(default_factory=FrictionSpec)
    scatter: ScatterSpec = field(default_factory=ScatterSpec)

    @property
    def active(self) -> bool:
        """True if the plant differs from the statics model in any way."""
        return self.frame_compliance.active or self.friction.active or self.scatter.active


def parse_rig(data: Any, where: Where) -> RigSpec:
    """Validate a ``rig:`` section (every key optional, zero when absent).

    Raises
    ------
    ConfigError
        Naming the key and the allowed range.
    """
    top = as_mapping(data, where, optional=("frame_compliance", "friction", "scatter"))
    cw = where.key("frame_compliance")
    c = as_mapping(top.get("frame_compliance", {}), cw,
                   optional=("tendon_fraction", "shared_fraction"))
    compliance = ComplianceSpec(**{
        k: as_float(c[k], cw.key(k), nonnegative=True, high=2.0) for k in c})
    fw = where.key("friction")
    f = as_mapping(top.get("friction", {}), fw,
                   optional=("coefficient", "wrap_angle_rad", "segment_stiffness_ratio"))
    friction = FrictionSpec(
        coefficient=as_float(f.get("coefficient", 0.0), fw.key("coefficient"),
                             nonnegative=True, high=1.0),
        wrap_angle_rad=as_float(f.get("wrap_angle_rad", 0.0), fw.key("wrap_angle_rad"),
                                nonnegative=True, high=4.0 * math.pi),
        segment_stiffness_ratio=as_float(f.get("segment_stiffness_ratio", 1.0),
                                         fw.key("segment_stiffness_ratio"),
                                         low=0.1, high=100.0),
    )
    sw = where.key("scatter")
    s = as_mapping(top.get("scatter", {}), sw,
                   optional=("spring_stiffness_fraction", "tendon_stiffness_fraction",
                             "node_position_std_m", "gain_fraction", "capstan_zero_std_rad",
                             "screw_zero_std_m", "seed"))
    scatter = ScatterSpec(
        spring_stiffness_fraction=as_float(s.get("spring_stiffness_fraction", 0.0),
                                           sw.key("spring_stiffness_fraction"),
                                           nonnegative=True, high=0.3),
        tendon_stiffness_fraction=as_float(s.get("tendon_stiffness_fraction", 0.0),
                                           sw.key("tendon_stiffness_fraction"),
                                           nonnegative=True, high=0.3),
        node_position_std_m=as_float(s.get("node_position_std_m", 0.0),
                                     sw.key("node_position_std_m"), nonnegative=True,
                                     high=0.002),
        gain_fraction=as_float(s.get("gain_fraction", 0.0), sw.key("gain_fraction"),
                               nonnegative=True, high=0.2),
        capstan_zero_std_rad=as_float(s.get("capstan_zero_std_rad", 0.0),
                                      sw.key("capstan_zero_std_rad"), nonnegative=True,
                                      high=0.2),
        screw_zero_std_m=as_float(s.get("screw_zero_std_m", 0.0), sw.key("screw_zero_std_m"),
                                  nonnegative=True, high=0.002),
        seed=as_int(s.get("seed", 0), sw.key("seed"), low=0),
    )
    return RigSpec(compliance, friction, scatter)


def scattered_config(config: WristConfig, scatter: ScatterSpec) -> WristConfig:
    """The mechanism as built: ``config`` with seeded stiffness and node scatter.

    Parameters
    ----------
    config : WristConfig
    scatter : ScatterSpec

    Returns
    -------
    WristConfig
        ``config`` itself when nothing is scattered.  Stiffness factors are clipped to
        [0.5, 1.5] (a 3σ draw of a 0.3 fraction would otherwise be non-physical).
    """
    if not scatter.active:
        return config
    rng = np.random.default_rng(scatter.seed)
    data = copy.deepcopy(config.raw)
    for element in data["elements"]:
        sigma = (scatter.tendon_stiffness_fraction if element["kind"] == "tendon"
                 else scatter.spring_stiffness_fraction)
        factor = float(np.clip(1.0 + sigma * rng.standard_normal(), 0.5, 1.5))
        element["stiffness_N_per_m"] = float(element["stiffness_N_per_m"]) * factor
    bodies = {b.name: b for b in config.bodies}
    for name in sorted(data["nodes"]):
        node = data["nodes"][name]
        offset = scatter.node_position_std_m * rng.standard_normal(3)
        if node["body"] in bodies and node["body"] != "carpal":
            node["position_m"] = [float(p + o) for p, o in
                                  zip(node["position_m"], offset, strict=True)]
    transmission = data["transmission"]
    corrections = transmission.setdefault("corrections", {})
    screws = set(transmission.get("screw", {}))
    for motor in [*transmission.get("capstans", {}), *sorted(screws)]:
        c = corrections.setdefault(motor, {})
        key, sigma = (("zero_offset_m", scatter.screw_zero_std_m) if motor in screws
                      else ("zero_offset_rad", scatter.capstan_zero_std_rad))
        c["gain"] = float(c.get("gain", 1.0)) * (1.0 + scatter.gain_fraction
                                                 * rng.standard_normal())
        c[key] = float(c.get(key, 0.0)) + sigma * rng.standard_normal()
    return parse_wrist_config(data, Where(f"{config.source} + rig scatter (seed "
                                          f"{scatter.seed})"))


class PrototypePlant(WristPlant):
    """A :class:`WristPlant` with frame compliance and tendon friction.

    Parameters
    ----------
    model : WristModel
        The true mechanism (scatter already applied, see :func:`scattered_config`).
    rig : RigSpec
    **kwargs
        As for :class:`WristPlant`.

    Attributes
    ----------
    palm_rest_lengths : ndarray, shape (4,)
        The palm-side rest lengths friction left the tendons at [m].
    effective_rest_lengths : ndarray, shape (4,)
        What the equilibrium was solved for: palm side plus frame deflection [m].
    capstan_tensions : ndarray, shape (4,)
        Tension on the capstan side of the guides, which loads the motors [N].
    """

    def __init__(self, model: WristModel, rig: RigSpec, **kwargs: Any) -> None:
        self.rig = rig
        tendons = [e for e in model.config.elements if e.kind == "tendon"]
        self._k = np.array([e.stiffness_N_per_m for e in tendons], dtype=float)
        self._k_mean = float(np.mean(self._k))
        mu_phi = rig.friction.coefficient * rig.friction.wrap_angle_rad
        k_seg = rig.friction.segment_stiffness_ratio * self._k
        self._band_up = (math.exp(mu_phi) - 1.0) / k_seg      # [m/N], palm side longer
        self._band_down = (1.0 - math.exp(-mu_phi)) / k_seg   # [m/N], palm side shorter
        self._k_seg = k_seg
        self.palm_rest_lengths: FloatArray | None = None
        self.effective_rest_lengths: FloatArray | None = None
        self.capstan_tensions = np.zeros(len(tendons))
        super().__init__(model, **kwargs)

    def frame_deflection(self, tensions: ArrayLike) -> FloatArray:
        """Rest-length lengthening of each tendon from frame compliance [m].

        Parameters
        ----------
        tensions : array_like, shape (4,)
            Tendon tensions [N].
        """
        t = np.asarray(tensions, dtype=float)
        c = self.rig.frame_compliance
        return (c.tendon_fraction * t + c.shared_fraction * float(np.sum(t))) / self._k

    def friction_band(self, commanded: ArrayLike, tensions: ArrayLike) -> tuple[FloatArray,
                                                                                 FloatArray]:
        """The interval the palm-side rest lengths stick in [m].

        Parameters
        ----------
        commanded : array_like, shape (4,)
            Capstan-side rest lengths the motors set [m].
        tensions : array_like, shape (4,)
            Palm-side tensions [N].

        Returns
        -------
        lower, upper : ndarray, shape (4,)
        """
        r = np.asarray(commanded, dtype=float)
        t = np.maximum(np.asarray(tensions, dtype=float), 0.0)
        return r - self._band_down * t, r + self._band_up * t

    def _solve(self, rest: FloatArray, start: EquilibriumResult | None) -> EquilibriumResult:
        if not (self.rig.frame_compliance.active or self.rig.friction.active):
            self.palm_rest_lengths = rest.copy()
            self.effective_rest_lengths = rest.copy()
            result = super()._solve(rest, start)
            self.capstan_tensions = result.tendon_tensions.copy()
            return result
        stuck = rest.copy() if self.palm_rest_lengths is None else self.palm_rest_lengths
        tensions = (np.zeros_like(rest) if start is None else start.tendon_tensions.copy())
        result = start
        effective = None
        relax = 1.0 / (1.0 + self.rig.frame_compliance.tendon_fraction
                       + 4.0 * self.rig.frame_compliance.shared_fraction)
        for _ in range(_MAX_ITERATIONS):
            lower, upper = self.friction_band(rest, tensions)
            palm = np.clip(stuck, lower, upper) if self.rig.friction.active else rest
            new_effective = palm + self.frame_deflection(tensions)
            result = super()._solve(new_effective, result)
            converged = (effective is not None
                         and float(np.max(np.abs(new_effective - effective))) < _TOLERANCE_M)
            effective = new_effective
            if converged:
                break
            tensions = tensions + relax * (result.tendon_tensions - tensions)
        assert result is not None and effective is not None
        self.palm_rest_lengths = palm
        self.effective_rest_lengths = effective
        self.capstan_tensions = np.maximum(
            result.tendon_tensions + self._k_seg * (palm - rest), 0.0
        ) if self.rig.friction.active else result.tendon_tensions.copy()
        return result

    def joint_efforts(self) -> FloatArray:
        """Effort each motor supplies, from the capstan-side tensions (see class)."""
        return -(self.actuation.matrix.T @ self.capstan_tensions)


def build_plant(model: WristModel, rig: RigSpec, **kwargs: Any) -> WristPlant:
    """The virtual wrist's plant: :class:`PrototypePlant` when ``rig`` is active.

    Parameters
    ----------
    model : WristModel
        The mechanism as configured (``wrist.yaml`` plus ``--plant`` overlays).
    rig : RigSpec
    **kwargs
        As for :class:`WristPlant`.
    """
    if not rig.active:
        return WristPlant(model, **kwargs)
    if rig.scatter.active:
        model = WristModel.from_wrist_config(scattered_config(model.config, rig.scatter))
    return PrototypePlant(model, rig, **kwargs)
