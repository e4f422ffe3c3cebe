"""The body shapes of ``wrist.yaml``'s ``contact`` section, as validated, frozen data.

Table 2's plates and carpal, the penalty of the contacts between them and their
optional physics (finite faces, through-openings, friction); read by
:func:`~wristctl.config.wrist.parse_wrist_config`, turned into contact points by
:func:`wristctl.statics.contact.contacts_from_shapes`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from wristctl.config._schema import Where, as_float, as_int, as_mapping, as_str

if TYPE_CHECKING:
    from wristctl.config.wrist import BodySpec


@dataclass(frozen=True)
class PlateSpec:
    """A forearm or palm plate for contact (Table 2: width w, thickness h).

    Attributes
    ----------
    body : str
    width_m, thickness_m : float
        Diameter or side (``ContactSpec.section``) and thickness [m].
    node_inset_m : float
        How far the tendon-node plane (body z = 0) lies inside the plate, measured from
        the face that looks at the other plate [m].
    facing : float
        +1 when that face looks along +z of the body frame (the forearm), −1 otherwise.
    corner_angle_deg : float
        Square section only: direction of a corner from +x (45: edges along x and y;
        0: corners on the axes, where the default tendon nodes sit).
    opening_diameter_m : float
        0 (the default): the carpal's end sits in a pocket and stops on the far face;
        > 0: an annular plate with a through-opening of this diameter: no far face for
        the carpal's end, and the opening's wall is a contact for the carpal's side
        and end (round section only) [m].
    """

    body: str
    width_m: float
    thickness_m: float
    node_inset_m: float
    facing: float
    corner_angle_deg: float = 45.0
    opening_diameter_m: float = 0.0

    @property
    def inner_face_z_m(self) -> float:
        """Body-frame z of the face towards the other plate [m]."""
        return self.facing * self.node_inset_m

    @property
    def outer_face_z_m(self) -> float:
        """Body-frame z of the far face, where the carpal's end stops [m]."""
        return -self.facing * (self.thickness_m - self.node_inset_m)


@dataclass(frozen=True)
class CarpalSpec:
    """The carpal for contact (Table 2: width w_c, height h_c), centred on its frame."""

    body: str
    width_m: float
    height_m: float
    corner_angle_deg: float = 45.0
    """Square section only: direction of a corner from +x (see :class:`PlateSpec`)."""


@dataclass(frozen=True)
class ContactSpec:
    """Body shapes and the penalty of the contacts between them.

    Attributes
    ----------
    stiffness_N_per_m : float
        Penalty stiffness ``k_c``: a contact force ``f`` penetrates ``f / k_c``.
    section : str
        ``"round"`` (Table 2's widths are diameters) or ``"square"`` (sides).
    rim_points : int
        Points per round outline.
    plates : (PlateSpec, PlateSpec)
        The fixed body's plate first.
    carpal : CarpalSpec
    face_band_m : float or None
        Finite plate faces: a contact point farther than the plate's radius from its
        axis carries no force, fading out smoothly over this band inside the rim [m];
        None (the default): every plate face is an infinite plane.
    friction_coefficient, friction_slip_m : float
        Coulomb's μ at the contacts (0: none) and its full-slip distance ε [m].
    """

    stiffness_N_per_m: float
    section: str
    rim_points: int
    plates: tuple[PlateSpec, PlateSpec]
    carpal: CarpalSpec
    face_band_m: float | None = None
    friction_coefficient: float = 0.0
    friction_slip_m: float = 1e-4


SECTIONS = ("round", "square")


def parse_contact(value: Any, where: Where, bodies: tuple[BodySpec, ...]) -> ContactSpec:
    """The ``contact`` section of ``wrist.yaml`` (``where`` names it) for the mechanism's
    ``bodies``.

    Raises
    ------
    ConfigError
        A missing or unknown key, a value of the wrong type or outside what is allowed.
    """
    spec = as_mapping(value, where, required=("stiffness_N_per_m", "section", "plates",
                                              "carpal"),
                       optional=("rim_points", "face_band_m", "friction_coefficient",
                                 "friction_slip_m"))
    names = [b.name for b in bodies]
    fixed = next(b.name for b in bodies if b.fixed)
    pw = where.key("plates")
    items = as_mapping(spec["plates"], pw, open_keys=True)
    if len(items) != 2 or fixed not in items:
        raise pw.error(f"expected two plates, one on the fixed body {fixed!r}; got "
                       f"{sorted(items)}")
    plates = []
    for name in sorted(items, key=lambda n: n != fixed):
        w = pw.key(name)
        if name not in names:
            raise w.error(f"unknown body {name!r}; bodies: {names}")
        p = as_mapping(items[name], w, required=("width_m", "thickness_m", "node_inset_m",
                                                 "facing"),
                       optional=("corner_angle_deg", "opening_diameter_m"))
        thickness = as_float(p["thickness_m"], w.key("thickness_m"), positive=True)
        facing = as_float(p["facing"], w.key("facing"))
        if facing not in (1.0, -1.0):
            raise w.key("facing").error(f"must be +1 or -1 (the inner face looks along "
                                        f"±z of the body frame), got {facing}")
        plates.append(PlateSpec(
            body=name,
            width_m=as_float(p["width_m"], w.key("width_m"), positive=True),
            thickness_m=thickness,
            node_inset_m=as_float(p["node_inset_m"], w.key("node_inset_m"),
                                  high=thickness),
            facing=facing,
            corner_angle_deg=as_float(p.get("corner_angle_deg", 45.0),
                                      w.key("corner_angle_deg")),
            opening_diameter_m=as_float(p.get("opening_diameter_m", 0.0),
                                        w.key("opening_diameter_m"), nonnegative=True),
        ))
    cw = where.key("carpal")
    c = as_mapping(spec["carpal"], cw, required=("body", "width_m", "height_m"),
                   optional=("corner_angle_deg",))
    carpal_body = as_str(c["body"], cw.key("body"),
                         choices=[n for n in names if n not in items])
    carpal_width = as_float(c["width_m"], cw.key("width_m"), positive=True)
    for plate in plates:
        _check_opening(plate, spec["section"], carpal_width, pw.key(plate.body))
    return ContactSpec(
        stiffness_N_per_m=as_float(spec["stiffness_N_per_m"], where.key("stiffness_N_per_m"),
                                   positive=True),
        section=as_str(spec["section"], where.key("section"), choices=SECTIONS),
        rim_points=as_int(spec.get("rim_points", 24), where.key("rim_points"), low=3,
                          high=720),
        plates=(plates[0], plates[1]),
        carpal=CarpalSpec(
            body=carpal_body,
            width_m=carpal_width,
            height_m=as_float(c["height_m"], cw.key("height_m"), positive=True),
            corner_angle_deg=as_float(c.get("corner_angle_deg", 45.0),
                                      cw.key("corner_angle_deg")),
        ),
        face_band_m=_face_band(spec, where, plates),
        # Plausible: dry friction of printed parts and metals (μ up to about 1.5), and a
        # full-slip distance between a micrometre and a few millimetres (0.1 written
        # for 0.1 mm is 100 mm).
        friction_coefficient=as_float(spec.get("friction_coefficient", 0.0),
                                      where.key("friction_coefficient"), nonnegative=True,
                                      plausible=(0.0, 1.5)),
        friction_slip_m=as_float(spec.get("friction_slip_m", 1e-4),
                                 where.key("friction_slip_m"), positive=True,
                                 plausible=(1e-6, 5e-3)),
    )


def _check_opening(plate: PlateSpec, section: Any, carpal_width_m: float,
                   where: Where) -> None:
    """A through-opening is round and lies between the carpal and the plate's rim."""
    d = plate.opening_diameter_m
    if d == 0.0:
        return
    w = where.key("opening_diameter_m")
    if section != "round":
        raise w.error("a through-opening is implemented for round sections only "
                      "(section: round); remove opening_diameter_m or set it to 0")
    if not carpal_width_m < d < plate.width_m:
        raise w.error(f"must lie between the carpal's width ({carpal_width_m} m: the carpal "
                      f"passes through it) and the plate's width ({plate.width_m} m), "
                      f"got {d} m; 0 is a pocket with a bottom")


def _face_band(spec: Mapping[str, Any], where: Where, plates: list[PlateSpec]
               ) -> float | None:
    """``contact.face_band_m`` [m]: absent or null is infinite planes; finite faces are
    round plates' (the band lies inside the smaller plate's radius)."""
    value = spec.get("face_band_m")
    if value is None:
        return None
    w = where.key("face_band_m")
    if spec["section"] != "round":
        raise w.error("finite plate faces are implemented for round plates only "
                      "(section: round); remove face_band_m or set it to null")
    smallest = min(0.5 * p.width_m for p in plates)
    return as_float(value, w, positive=True, high=0.5 * smallest,
                    plausible=(1e-5, 2e-3))
