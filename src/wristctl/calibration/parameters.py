"""The parameters ``calibrate fit`` can identify, and how each one enters the config.

Every parameter is a scalar in SI units with a *scale* (its typical size, used to
condition the least-squares problem and to judge its uncertainty) and a function
that writes it into a ``wrist.yaml`` overlay.  Groups of elements share one value:
``spring_stiffness`` multiplies every spring's stiffness by the same factor (the
value reported is their mean), ``spring_free_length`` shifts every spring's rest
length by the same amount; likewise ``tendon_stiffness`` for the four tendons.  A
node offset moves one palm tendon node in the palm frame's x–y plane (asymmetry,
which couples the two tilt axes).

Parameters are listed in *priority order*: when the data cannot tell two of them
apart, the fit keeps the earlier one free and holds the later one at its configured
value (a palm's mass is weighed more easily than a spring's stiffness is measured).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wristctl.config.wrist import WristConfig

FloatArray = NDArray[np.float64]

#: The palm nodes whose x–y position ``--node-offsets`` adds to the fit.
PALM_TENDON_NODES: tuple[str, ...] = ("N5", "N6", "N7", "N8")


@dataclass(frozen=True)
class Parameter:
    """One identifiable quantity.

    Attributes
    ----------
    name : str
        Dotted name (``M1.gain``, ``springs.stiffness`` …), as reported.
    unit : str
        Unit of the reported value (``display`` × SI value).
    display : float
        Factor from SI to the reported unit (``rad → deg`` is 180/π).
    scale : float
        Typical size in SI units: conditions the fit, and the uncertainty of a
        parameter is judged against it.
    lower, upper : float
        Bounds in SI units (physical: positive stiffness and mass, modest gains).
    nominal : float
        The configured value the fit starts from [SI].
    write : callable
        ``write(overlay, value)`` puts the value into a ``wrist.yaml`` overlay dict.
    """

    name: str
    unit: str
    display: float
    scale: float
    lower: float
    upper: float
    nominal: float
    write: Callable[[dict[str, Any], float], None]


def _branch(overlay: dict[str, Any], *keys: str) -> dict[str, Any]:
    node = overlay
    for k in keys:
        node = node.setdefault(k, {})
    return node


def _set_elements(overlay: dict[str, Any], values: dict[str, dict[str, float]]) -> None:
    """Merge per-element keys into the overlay's ``elements`` list (by name)."""
    items = {e["name"]: e for e in overlay.setdefault("elements", [])}
    for name, keys in values.items():
        if name not in items:
            items[name] = {"name": name}
            overlay["elements"].append(items[name])
        items[name].update(keys)


def catalogue(config: WristConfig, *, node_offsets: bool = False) -> list[Parameter]:
    """Every parameter of ``config`` the fit may identify, in priority order.

    Parameters
    ----------
    config : WristConfig
        The configuration (with any calibration already applied) the fit starts from.
    node_offsets : bool
        Add the x–y offsets of the palm's tendon nodes (8 more parameters).

    Returns
    -------
    list of Parameter
    """
    tr = config.transmission
    deg = 180.0 / math.pi
    params: list[Parameter] = []
    motors = [(m, "capstan") for m in tr.capstans] + [(m, "screw") for m in tr.screw]
    for m, _kind in motors:
        params.append(Parameter(
            f"{m}.gain", "", 1.0, 0.1, 0.5, 2.0, tr.gains[m],
            lambda o, v, m=m: _branch(o, "transmission", "corrections", m).__setitem__("gain", v),
        ))
    for m, kind in motors:
        key = "zero_offset_rad" if kind == "capstan" else "zero_offset_m"
        unit, disp, scale, span = ("deg", deg, math.radians(1.0), math.radians(30.0)) \
            if kind == "capstan" else ("mm", 1e3, 1e-3, 0.02)
        z = tr.zero_offsets[m]
        params.append(Parameter(
            f"{m}.zero_offset", unit, disp, scale, z - span, z + span, z,
            lambda o, v, m=m, key=key: _branch(o, "transmission", "corrections", m)
            .__setitem__(key, v),
        ))
    springs = [e for e in config.elements if e.kind == "spring"]
    tendons = list(config.tendons)
    params.append(_group_stiffness("springs.stiffness", springs))
    params.append(_group_stiffness("tendons.stiffness", tendons))
    mean_free = float(np.mean([e.rest_length_m for e in springs]))
    free0 = {e.name: e.rest_length_m for e in springs}
    params.append(Parameter(
        "springs.free_length", "mm", 1e3, 1e-3, 0.2 * mean_free, 2.0 * mean_free, mean_free,
        lambda o, v: _set_elements(o, {n: {"rest_length_m": L + (v - mean_free)}
                                       for n, L in free0.items()}),
    ))
    if node_offsets:
        nodes = {nd.name: nd for nd in config.nodes}
        for n in PALM_TENDON_NODES:
            node = nodes[n]
            for axis, i in (("x", 0), ("y", 1)):
                p0 = tuple(node.position_m)

                def write(o: dict[str, Any], v: float, n: str = n, i: int = i,
                          p0: tuple[float, ...] = p0) -> None:
                    pos = list(_branch(o, "nodes", n).get("position_m", p0))
                    pos[i] = v
                    _branch(o, "nodes", n)["position_m"] = pos

                params.append(Parameter(f"{n}.{axis}", "mm", 1e3, 1e-3, p0[i] - 0.005,
                                        p0[i] + 0.005, p0[i], write))
    palm = config.body("palm")
    for axis, i in (("x", 0), ("y", 1), ("z", 2)):
        com0 = tuple(palm.com_m)

        def write_com(o: dict[str, Any], v: float, i: int = i,
                      com0: tuple[float, ...] = com0) -> None:
            com = list(_branch(o, "bodies", "palm").get("com_m", com0))
            com[i] = v
            _branch(o, "bodies", "palm")["com_m"] = com

        params.append(Parameter(f"palm.com_{axis}", "mm", 1e3, 1e-3, com0[i] - 0.05,
                                com0[i] + 0.05, com0[i], write_com))
    params.append(Parameter(
        "palm.mass", "kg", 1.0, 0.1 * palm.mass_kg, 0.1 * palm.mass_kg, 10.0 * palm.mass_kg,
        palm.mass_kg,
        lambda o, v: _branch(o, "bodies", "palm").__setitem__("mass_kg", v),
    ))
    return params


def _group_stiffness(name: str, elements: Sequence[Any]) -> Parameter:
    """One factor on a group's stiffnesses, reported as the group's mean [N/m]."""
    k0 = {e.name: e.stiffness_N_per_m for e in elements}
    mean = float(np.mean(list(k0.values())))
    return Parameter(
        name, "N/m", 1.0, 0.1 * mean, 0.05 * mean, 20.0 * mean, mean,
        lambda o, v: _set_elements(o, {n: {"stiffness_N_per_m": k * v / mean}
                                       for n, k in k0.items()}),
    )


def select(params: Sequence[Parameter], names: Sequence[str] | None) -> list[Parameter]:
    """The parameters named (all when None), in catalogue order.

    Raises
    ------
    ValueError
        A name the catalogue does not have, or an empty list (the message lists the
        known names).
    """
    if names is None:
        return list(params)
    known = {p.name: p for p in params}
    if not names:
        raise ValueError(f"no calibration parameter named; known: {list(known)}")
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(f"unknown calibration parameter(s) {unknown}; known: {list(known)}")
    wanted = set(names)
    return [p for p in params if p.name in wanted]


def overlay_for(params: Sequence[Parameter], values: FloatArray) -> dict[str, Any]:
    """A ``wrist.yaml`` overlay that sets every parameter to its value [SI]."""
    overlay: dict[str, Any] = {}
    for p, v in zip(params, values, strict=True):
        p.write(overlay, float(v))
    return overlay
