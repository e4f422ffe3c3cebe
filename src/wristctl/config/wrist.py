"""The wrist mechanism as validated, frozen data (``config/wrist.yaml``).

The loader checks types, keys, signs and references once, at load, and raises
:class:`~wristctl.errors.ConfigError` naming the file, the key and what is allowed.
Whether the mechanism has a stable equilibrium at neutral is a physical check and is
done by :meth:`wristctl.statics.WristModel.from_config`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wristctl.config._schema import (
    Where,
    as_bool,
    as_float,
    as_int,
    as_list,
    as_mapping,
    as_str,
    as_vector,
    load_yaml,
    merge_overlay,
)
from wristctl.config.contact import ContactSpec, parse_contact
from wristctl.config.tilt_correction import TiltCorrection, parse_tilt_correction
from wristctl.paths import default_config_file

ELEMENT_KINDS = ("tendon", "spring")


@dataclass(frozen=True)
class BodySpec:
    """A rigid body.

    Attributes
    ----------
    name : str
    fixed : bool
        True for the forearm (the world frame).
    mass_kg : float
    com_m : tuple of 3 float
        Centre of mass in the body frame [m].
    assembly_position_m : tuple of 3 float
        Body-frame origin in the world at assembly [m]; the solver's cold start.
    assembly_quaternion_wxyz : tuple of 4 float
        Body orientation at assembly, unit, scalar first.
    """

    name: str
    fixed: bool
    mass_kg: float
    com_m: tuple[float, float, float]
    assembly_position_m: tuple[float, float, float]
    assembly_quaternion_wxyz: tuple[float, float, float, float]


@dataclass(frozen=True)
class NodeSpec:
    """A connection point fixed in a body, in that body's frame [m]."""

    name: str
    body: str
    position_m: tuple[float, float, float]


@dataclass(frozen=True)
class ElementSpec:
    """An elastic element between two nodes.

    Attributes
    ----------
    name : str
        ``q1`` .. ``q20`` in the default mechanism.
    kind : str
        ``"tendon"`` (rest length set by the motors) or ``"spring"`` (passive).
    nodes : tuple of 2 str
        The nodes it joins, in order (a, b).
    stiffness_N_per_m : float
    rest_length_m : float
        Rest (tendon, neutral value) or free (spring) length [m].
    tension_only : bool
        If True the element carries no compression (a cable or extension spring).
    damping_N_s_per_m : float
        For dynamics only; the statics ignores it.
    max_tension_N : float or None
        A tendon's tension cap [N] (NTRT's actuator: the drive stops shortening at
        this tension and pays out above it, so the tendon becomes a constant-force
        element of this tension while capped); None (the default) is no cap.
    """

    name: str
    kind: str
    nodes: tuple[str, str]
    stiffness_N_per_m: float
    rest_length_m: float
    tension_only: bool
    damping_N_s_per_m: float
    max_tension_N: float | None = None


@dataclass(frozen=True)
class TransmissionSpec:
    """Joint-side transmission: capstans, screw and movable pulleys.

    Attributes
    ----------
    capstan_radius_m : float
    pulley_ratio : float
        Tendon shortening per metre of nut travel (2 for a movable pulley).
    capstans : mapping str -> (str, str)
        Per capstan motor the tendon a positive angle shortens, then the one it lengthens.
    screw : mapping str -> tuple of str
        Per screw motor the tendons a positive nut travel shortens.
    gains : mapping str -> float
        Per motor, the factor on its nominal effect on the tendons (1 when not
        configured): what calibration measures as the transmission gain.
    zero_offsets : mapping str -> float
        Per motor, the joint coordinate [rad for a capstan, m for the screw] at which
        the tendons have their configured rest lengths (0 when not configured).
    """

    capstan_radius_m: float
    pulley_ratio: float
    capstans: Mapping[str, tuple[str, str]]
    screw: Mapping[str, tuple[str, ...]]
    gains: Mapping[str, float]
    zero_offsets: Mapping[str, float]


@dataclass(frozen=True)
class LimitsSpec:
    """Mechanical limits checked on every commanded state."""

    min_remaining_tendon_length_m: float
    tension_min_N: float
    tension_max_N: float


@dataclass(frozen=True)
class SolverSpec:
    """Convergence criteria of the statics solver (per free body, infinity norm)."""

    force_tolerance_N: float
    moment_tolerance_Nm: float
    max_iterations: int


@dataclass(frozen=True)
class WristConfig:
    """The whole mechanism.  Build with :func:`load_wrist_config`."""

    source: str
    gravity_m_s2: tuple[float, float, float]
    bodies: tuple[BodySpec, ...]
    nodes: tuple[NodeSpec, ...]
    elements: tuple[ElementSpec, ...]
    transmission: TransmissionSpec
    limits: LimitsSpec
    solver: SolverSpec
    raw: Mapping[str, Any]
    """The parsed document, kept so that overlays can be applied to it."""
    contact: ContactSpec | None = None
    """Body shapes for contact; None: the bodies pass through each other."""
    tilt_correction: TiltCorrection | None = None
    """A calibration's residual tilt correction (docs/calibration.md); the statics ignore it."""

    def body(self, name: str) -> BodySpec:
        """Return the body called ``name``."""
        for b in self.bodies:
            if b.name == name:
                return b
        raise KeyError(name)

    @property
    def free_bodies(self) -> tuple[BodySpec, ...]:
        """The bodies the statics solves for, in file order."""
        return tuple(b for b in self.bodies if not b.fixed)

    @property
    def tendons(self) -> tuple[ElementSpec, ...]:
        """The motor-driven elements, in file order."""
        return tuple(e for e in self.elements if e.kind == "tendon")


def load_wrist_config(
    path: str | Path | None = None,
    overlays: tuple[str | Path, ...] = (),
) -> WristConfig:
    """Load and validate a wrist configuration.

    Parameters
    ----------
    path : str or Path, optional
        The configuration file; the built-in ``wrist.yaml`` when None.
    overlays : tuple of str or Path
        YAML files in the same schema applied on top, in order (a plant that differs
        from the model, a calibration).  An overlay may only change keys and named
        elements the base has.

    Returns
    -------
    WristConfig

    Raises
    ------
    ConfigError
        Naming the file, the key and what is allowed.
    """
    data, where = load_yaml(default_config_file("wrist.yaml") if path is None else path)
    data, sources = _with_overlays(_with_default_corrections(data), [where.source], overlays)
    return parse_wrist_config(data, Where(" + ".join(sources)))


def overlaid(config: WristConfig, overlays: Sequence[str | Path]) -> WristConfig:
    """``config`` with YAML overlays applied on top, in order (``--plant``, calibrations).

    Parameters
    ----------
    config : WristConfig
    overlays : sequence of str or Path
        Files in the ``wrist.yaml`` schema; each may only change keys and named
        elements the base has.

    Returns
    -------
    WristConfig
        ``config`` itself when there is no overlay; its source names every file.

    Raises
    ------
    ConfigError
        Naming the overlay, the key and what is allowed.
    """
    if not overlays:
        return config
    data, sources = _with_overlays(config.raw, [config.source], overlays)
    return parse_wrist_config(data, Where(" + ".join(sources)))


def _with_overlays(data: Any, sources: list[str],
                   overlays: Sequence[str | Path]) -> tuple[Any, list[str]]:
    for overlay in overlays:
        odata, owhere = load_yaml(overlay)
        # A calibration's own section, not in wrist.yaml: replaced whole, never merged.
        fix = isinstance(odata, dict) and "tilt_correction" in odata
        extra = {"tilt_correction": odata.pop("tilt_correction")} if fix else {}
        data = merge_overlay(data, odata, owhere)
        data = {**data, **extra} if fix else data
        sources.append(owhere.source)
    return data, sources


def palm_with_load(config: WristConfig, mass_kg: float,
                   point_m: Sequence[float]) -> dict[str, Any]:
    """The ``bodies.palm`` overlay of a mass hung on the palm at a palm-frame point.

    Parameters
    ----------
    config : WristConfig
    mass_kg : float
        The hung mass [kg].
    point_m : sequence of 3 floats
        Where it hangs, palm frame [m].

    Returns
    -------
    dict
        ``{"mass_kg": …, "com_m": […]}``: the palm and load as one body.
    """
    palm = config.body("palm")
    m = palm.mass_kg + mass_kg
    com = [(c * palm.mass_kg + p * mass_kg) / m
           for c, p in zip(palm.com_m, point_m, strict=True)]
    return {"mass_kg": m, "com_m": com}


def mounted(config: WristConfig, *, gravity_m_s2: Sequence[float] | None = None,
            load: tuple[float, Sequence[float]] | None = None,
            label: str = "mount") -> WristConfig:
    """The mechanism as mounted for a run: another gravity, a mass hung on the palm.

    Parameters
    ----------
    config : WristConfig
    gravity_m_s2 : sequence of 3 floats, optional
        [m/s², forearm frame]; unchanged when None.
    load : (mass [kg], point [m] in the palm frame), optional
        Folded into the palm's mass and centre of mass (:func:`palm_with_load`).
    label : str
        Names the change in the configuration's source (error messages).

    Returns
    -------
    WristConfig
        ``config`` itself when nothing changes.
    """
    overlay: dict[str, Any] = {}
    if gravity_m_s2 is not None:
        overlay["gravity_m_s2"] = [float(g) for g in gravity_m_s2]
    if load is not None:
        overlay["bodies"] = {"palm": palm_with_load(config, *load)}
    if not overlay:
        return config
    data = merge_overlay(config.raw, overlay, Where(label))
    return parse_wrist_config(data, Where(f"{config.source} + {label}"))


def _with_default_corrections(data: Any) -> Any:
    """Spell out the default ``transmission.corrections`` when a file omits them.

    An overlay may only change keys its base has; a calibration must also apply to a
    ``wrist.yaml`` written before corrections existed.  Anything malformed is left
    for the parser to report.
    """
    tr = data.get("transmission") if isinstance(data, dict) else None
    if not isinstance(tr, dict) or "corrections" in tr:
        return data
    capstans, screw = tr.get("capstans"), tr.get("screw")
    if not isinstance(capstans, dict) or not isinstance(screw, dict):
        return data
    corrections = {**{str(m): {"gain": 1.0, "zero_offset_rad": 0.0} for m in capstans},
                   **{str(m): {"gain": 1.0, "zero_offset_m": 0.0} for m in screw}}
    return {**data, "transmission": {**tr, "corrections": corrections}}


def parse_wrist_config(data: Any, where: Where) -> WristConfig:
    """Validate a parsed wrist document (see :func:`load_wrist_config`)."""
    top = as_mapping(
        data,
        where,
        required=("bodies", "nodes", "elements", "transmission", "limits"),
        optional=("gravity_m_s2", "solver", "contact", "tilt_correction"),
    )
    gravity = (
        as_vector(top["gravity_m_s2"], where.key("gravity_m_s2"), 3)
        if "gravity_m_s2" in top
        else (0.0, 0.0, -9.81)
    )
    bodies = _parse_bodies(top["bodies"], where.key("bodies"))
    body_names = {b.name for b in bodies}
    nodes = _parse_nodes(top["nodes"], where.key("nodes"), body_names)
    node_names = {n.name for n in nodes}
    elements = _parse_elements(top["elements"], where.key("elements"), node_names, nodes)
    transmission = _parse_transmission(top["transmission"], where.key("transmission"), elements)
    limits = _parse_limits(top["limits"], where.key("limits"))
    solver = _parse_solver(top.get("solver", {}), where.key("solver"))
    contact = (parse_contact(top["contact"], where.key("contact"), bodies)
               if "contact" in top else None)
    correction = (parse_tilt_correction(top["tilt_correction"], where.key("tilt_correction"))
                  if "tilt_correction" in top else None)
    return WristConfig(
        source=where.source, gravity_m_s2=gravity,  # type: ignore[arg-type]
        bodies=bodies, nodes=nodes, elements=elements, transmission=transmission,
        limits=limits, solver=solver, raw=data, contact=contact, tilt_correction=correction)


# Plausibility ranges of a desk-sized tendon-driven wrist (docs/configuration.md):
# ((plausible low, plausible high), hard limit).  Beyond the hard limit a value is
# refused (exit 2); outside the plausible range it is read with a warning, so that
# 10 mm written as 10 m is caught and an unusual but real rig is not refused.
LENGTH_M = ((0.0, 0.2), 1.0)
"""Node coordinates and rest lengths [m]: plausible up to 0.2 m, at most 1 m."""
MASS_KG = ((0.01, 5.0), 50.0)
"""Body masses [kg]: plausible 10 g to 5 kg, at most 50 kg."""
STIFFNESS_N_PER_M = ((10.0, 1e6), 1e7)
"""Tendon and spring stiffnesses [N/m]: plausible 10 N/m to 1 MN/m, at most 10 MN/m."""
MAX_TENSION_N = ((1.0, 100.0), 1000.0)
"""Tendon tension caps [N]: plausible 1–100 N (NTRT's default is 10 N in a centimetre
world), at most 1 kN."""
CAPSTAN_RADIUS_M = ((0.002, 0.05), 0.2)
"""Capstan radius [m]: plausible 2 to 50 mm, at most 0.2 m (10 mm written as 10 is refused)."""


def _parse_bodies(value: Any, where: Where) -> tuple[BodySpec, ...]:
    items = as_mapping(value, where, open_keys=True)
    bodies = []
    for name, spec in items.items():
        w = where.key(name)
        spec = as_mapping(
            spec,
            w,
            required=("fixed", "mass_kg", "com_m", "assembly_position_m",
                      "assembly_quaternion_wxyz"),
        )
        q = as_vector(spec["assembly_quaternion_wxyz"], w.key("assembly_quaternion_wxyz"), 4)
        norm = sum(c * c for c in q) ** 0.5
        if abs(norm - 1.0) > 1e-6:
            raise w.key("assembly_quaternion_wxyz").error(
                f"must be a unit quaternion (w, x, y, z), got norm {norm:.6g}"
            )
        bodies.append(
            BodySpec(
                name=name,
                fixed=as_bool(spec["fixed"], w.key("fixed")),
                mass_kg=as_float(spec["mass_kg"], w.key("mass_kg"), positive=True,
                                 high=MASS_KG[1], plausible=MASS_KG[0]),
                com_m=as_vector(spec["com_m"], w.key("com_m"), 3),  # type: ignore[arg-type]
                assembly_position_m=as_vector(  # type: ignore[arg-type]
                    spec["assembly_position_m"], w.key("assembly_position_m"), 3
                ),
                assembly_quaternion_wxyz=q,  # type: ignore[arg-type]
            )
        )
    fixed = [b.name for b in bodies if b.fixed]
    if len(fixed) != 1:
        raise where.error(f"exactly one body must be fixed (the forearm); fixed bodies: {fixed}")
    if not any(not b.fixed for b in bodies):
        raise where.error("at least one body must be free")
    return tuple(bodies)


def _parse_nodes(value: Any, where: Where, body_names: set[str]) -> tuple[NodeSpec, ...]:
    items = as_mapping(value, where, open_keys=True)
    nodes = []
    for name, spec in items.items():
        w = where.key(name)
        spec = as_mapping(spec, w, required=("body", "position_m"))
        body = as_str(spec["body"], w.key("body"), choices=sorted(body_names))
        position = as_vector(spec["position_m"], w.key("position_m"), 3)
        for j, x in enumerate(position):  # each coordinate within the bounds of a length
            as_float(x, w.key("position_m").key(j), low=-LENGTH_M[1], high=LENGTH_M[1],
                     plausible=(-LENGTH_M[0][1], LENGTH_M[0][1]))
        nodes.append(NodeSpec(name, body, position))  # type: ignore[arg-type]
    if not nodes:
        raise where.error("at least one node is required")
    return tuple(nodes)


def _parse_elements(
    value: Any, where: Where, node_names: set[str], nodes: tuple[NodeSpec, ...]
) -> tuple[ElementSpec, ...]:
    items = as_list(value, where, min_items=1)
    body_of = {n.name: n.body for n in nodes}
    seen: set[str] = set()
    elements = []
    for i, spec in enumerate(items):
        w = where.key(i)
        spec = as_mapping(
            spec,
            w,
            required=("name", "kind", "nodes", "stiffness_N_per_m", "rest_length_m"),
            optional=("tension_only", "damping_N_s_per_m", "max_tension_N"),
        )
        name = as_str(spec["name"], w.key("name"))
        if name in seen:
            raise w.key("name").error(f"duplicate element name {name!r}; names must be unique")
        seen.add(name)
        ends = as_list(spec["nodes"], w.key("nodes"))
        if len(ends) != 2:
            raise w.key("nodes").error(f"expected exactly 2 node names, got {len(ends)}")
        a = as_str(ends[0], w.key("nodes").key(0))
        b = as_str(ends[1], w.key("nodes").key(1))
        for j, n in enumerate((a, b)):
            if n not in node_names:
                raise w.key("nodes").key(j).error(
                    f"unknown node {n!r}; known nodes: {sorted(node_names, key=_natural)}"
                )
        if body_of[a] == body_of[b]:
            raise w.key("nodes").error(
                f"both ends are on body {body_of[a]!r}; an element must join two bodies"
            )
        kind = as_str(spec["kind"], w.key("kind"), choices=ELEMENT_KINDS)
        elements.append(
            ElementSpec(
                name=name,
                kind=kind,
                nodes=(a, b),
                stiffness_N_per_m=as_float(
                    spec["stiffness_N_per_m"], w.key("stiffness_N_per_m"), positive=True,
                    high=STIFFNESS_N_PER_M[1], plausible=STIFFNESS_N_PER_M[0],
                ),
                # A tendon of rest length 0 is a cable of force k·L (paper §4.2 drives
                # q1 to 0); a spring needs a free length.
                rest_length_m=as_float(spec["rest_length_m"], w.key("rest_length_m"),
                                       positive=kind != "tendon", nonnegative=True,
                                       high=LENGTH_M[1], plausible=(0.0, LENGTH_M[0][1])),
                tension_only=as_bool(spec.get("tension_only", True), w.key("tension_only")),
                damping_N_s_per_m=as_float(
                    spec.get("damping_N_s_per_m", 0.0), w.key("damping_N_s_per_m"),
                    nonnegative=True, high=1e4,
                ),
                max_tension_N=_max_tension(spec.get("max_tension_N"), kind,
                                           w.key("max_tension_N")),
            )
        )
    return tuple(elements)


def _max_tension(value: Any, kind: str, where: Where) -> float | None:
    """A tendon's ``max_tension_N`` [N]: absent or null is no cap; a cap is a tendon's
    (a passive spring has no drive that could pay out)."""
    if value is None:
        return None
    if kind != "tendon":
        raise where.error(f"a tension cap is a tendon's (its drive pays out above it); this "
                          f"element is a {kind!r}: remove max_tension_N or set it to null")
    return as_float(value, where, positive=True, high=MAX_TENSION_N[1],
                    plausible=MAX_TENSION_N[0])


def _parse_transmission(
    value: Any, where: Where, elements: tuple[ElementSpec, ...]
) -> TransmissionSpec:
    spec = as_mapping(
        value, where, required=("capstan_radius_m", "pulley_ratio", "capstans", "screw"),
        optional=("corrections",),
    )
    tendons = [e.name for e in elements if e.kind == "tendon"]

    def tendon_list(v: Any, w: Where, n: int | None) -> tuple[str, ...]:
        names = as_list(v, w, min_items=1)
        if n is not None and len(names) != n:
            raise w.error(f"expected {n} tendon names, got {len(names)}")
        out = tuple(as_str(t, w.key(i), choices=tendons) for i, t in enumerate(names))
        if len(set(out)) != len(out):
            raise w.error(f"a tendon is listed twice: {list(out)}")
        return out

    capstans_w = where.key("capstans")
    capstans = {
        str(m): tendon_list(pair, capstans_w.key(str(m)), 2)
        for m, pair in as_mapping(spec["capstans"], capstans_w, open_keys=True).items()
    }
    screw_w = where.key("screw")
    screw = {
        str(m): tendon_list(ts, screw_w.key(str(m)), None)
        for m, ts in as_mapping(spec["screw"], screw_w, open_keys=True).items()
    }
    clash = set(capstans) & set(screw)
    if clash:
        raise where.error(f"motor(s) {sorted(clash)} listed both as capstan and as screw")
    gains, zero_offsets = _parse_corrections(spec.get("corrections", {}),
                                             where.key("corrections"), capstans, screw)
    return TransmissionSpec(
        capstan_radius_m=as_float(spec["capstan_radius_m"], where.key("capstan_radius_m"),
                                  positive=True, high=CAPSTAN_RADIUS_M[1],
                                  plausible=CAPSTAN_RADIUS_M[0]),
        pulley_ratio=as_float(spec["pulley_ratio"], where.key("pulley_ratio"), positive=True,
                              high=10.0),
        capstans=capstans,  # type: ignore[arg-type]
        screw=screw,
        gains=gains,
        zero_offsets=zero_offsets,
    )


def _parse_corrections(value: Any, where: Where, capstans: Mapping[str, Any],
                       screw: Mapping[str, Any]) -> tuple[dict[str, float], dict[str, float]]:
    """``corrections: {M1: {gain: 1.0, zero_offset_rad: 0.0}, M3: {gain, zero_offset_m}}``.

    The offset's unit follows the motor's kind, so a capstan offset cannot be read
    as metres by mistake.
    """
    motors = {**{m: "zero_offset_rad" for m in capstans}, **{m: "zero_offset_m" for m in screw}}
    gains = dict.fromkeys(motors, 1.0)
    offsets = dict.fromkeys(motors, 0.0)
    for name, item in as_mapping(value, where, optional=tuple(motors)).items():
        w = where.key(name)
        offset_key = motors[name]
        entry = as_mapping(item, w, optional=("gain", offset_key))
        if "gain" in entry:
            gains[name] = as_float(entry["gain"], w.key("gain"), positive=True)
        if offset_key in entry:
            offsets[name] = as_float(entry[offset_key], w.key(offset_key))
    return gains, offsets


def _parse_limits(value: Any, where: Where) -> LimitsSpec:
    spec = as_mapping(
        value,
        where,
        required=("min_remaining_tendon_length_m", "tension_min_N", "tension_max_N"),
    )
    t_min = as_float(spec["tension_min_N"], where.key("tension_min_N"), nonnegative=True)
    t_max = as_float(spec["tension_max_N"], where.key("tension_max_N"), positive=True)
    if t_max <= t_min:
        raise where.key("tension_max_N").error(
            f"must exceed tension_min_N ({t_min} N), got {t_max} N"
        )
    return LimitsSpec(
        min_remaining_tendon_length_m=as_float(
            spec["min_remaining_tendon_length_m"],
            where.key("min_remaining_tendon_length_m"),
            nonnegative=True,
        ),
        tension_min_N=t_min,
        tension_max_N=t_max,
    )


def _parse_solver(value: Any, where: Where) -> SolverSpec:
    spec = as_mapping(
        value, where, optional=("force_tolerance_N", "moment_tolerance_Nm", "max_iterations")
    )
    return SolverSpec(
        force_tolerance_N=as_float(spec.get("force_tolerance_N", 1e-9),
                                   where.key("force_tolerance_N"), positive=True),
        moment_tolerance_Nm=as_float(spec.get("moment_tolerance_Nm", 1e-10),
                                     where.key("moment_tolerance_Nm"), positive=True),
        max_iterations=as_int(spec.get("max_iterations", 60), where.key("max_iterations"),
                              low=1, high=10_000),
    )


def _natural(name: str) -> tuple[str, int]:
    head = name.rstrip("0123456789")
    tail = name[len(head):]
    return head, int(tail) if tail else -1
