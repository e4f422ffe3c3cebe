"""Foxglove messages as plain JSON-ready dicts, built by pure functions.

The message layouts are Foxglove's published JSON schemas, shipped unchanged in
``foxglove_schemas/`` (its README says where they come from); :func:`schema_text`
returns them for the MCAP schema records.  In Foxglove's JSON encoding a time is
``{"sec", "nsec"}``, a quaternion is ``{x, y, z, w}`` (this project's ``(w, x, y, z)``
is reordered here, at the edge) and an enum is its integer value.

Nothing here touches a file or the statics: :func:`wrist_entity` draws an equilibrium
already solved (its element end points, tensions and contact points), so the same
picture can be drawn from any source of equilibria.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from importlib import resources
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wristctl.statics.rotations import quaternion_multiply

FloatArray = NDArray[np.float64]

#: Foxglove schema name → file in ``foxglove_schemas/``.
SCHEMA_FILES = {
    "foxglove.SceneUpdate": "SceneUpdate.json",
    "foxglove.PoseInFrame": "PoseInFrame.json",
    "foxglove.FrameTransform": "FrameTransform.json",
    "foxglove.Log": "Log.json",
}

#: ``foxglove.LineType`` value of a list of separate segments.
LINE_LIST = 2

#: ``foxglove.LogLevel`` values.
LOG_INFO = 2
LOG_WARNING = 3
LOG_ERROR = 4


@cache
def schema_text(name: str) -> bytes:
    """The published JSON schema of ``name`` (e.g. ``"foxglove.SceneUpdate"``), as bytes.

    Raises
    ------
    KeyError
        ``name`` is not one of :data:`SCHEMA_FILES`.
    """
    files = resources.files("wristctl.export") / "foxglove_schemas"
    return (files / SCHEMA_FILES[name]).read_bytes()


def time(t_ns: int) -> dict[str, int]:
    """A Foxglove time ``{sec, nsec}`` from nanoseconds (≥ 0)."""
    if t_ns < 0:
        raise ValueError(f"a Foxglove time is at or after 1970, got {t_ns} ns")
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def vector3(v: Any) -> dict[str, float]:
    """``{x, y, z}`` of a 3-vector [m]."""
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def quaternion(q_wxyz: Any) -> dict[str, float]:
    """Foxglove's ``{x, y, z, w}`` of a scalar-first quaternion ``(w, x, y, z)``."""
    return {"x": float(q_wxyz[1]), "y": float(q_wxyz[2]), "z": float(q_wxyz[3]),
            "w": float(q_wxyz[0])}


_IDENTITY = {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
             "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}


def pose(position_m: Any, q_wxyz: Any) -> dict[str, Any]:
    """A ``foxglove.Pose``: position [m] and orientation."""
    return {"position": vector3(position_m), "orientation": quaternion(q_wxyz)}


def pose_in_frame(t_ns: int, frame_id: str, position_m: Any, q_wxyz: Any) -> dict[str, Any]:
    """A ``foxglove.PoseInFrame`` message."""
    return {"timestamp": time(t_ns), "frame_id": frame_id, "pose": pose(position_m, q_wxyz)}


def frame_transform(t_ns: int, parent: str, child: str, position_m: Any,
                    q_wxyz: Any) -> dict[str, Any]:
    """A ``foxglove.FrameTransform``: the pose of frame ``child`` in frame ``parent``."""
    return {"timestamp": time(t_ns), "parent_frame_id": parent, "child_frame_id": child,
            "translation": vector3(position_m), "rotation": quaternion(q_wxyz)}


def log(t_ns: int, level: int, message: str, name: str = "wristctl") -> dict[str, Any]:
    """A ``foxglove.Log`` message (no source file: ``file`` empty, ``line`` 0)."""
    return {"timestamp": time(t_ns), "level": int(level), "message": message, "name": name,
            "file": "", "line": 0}


def color(r: float, g: float, b: float, a: float = 1.0) -> dict[str, float]:
    """A ``foxglove.Color``, components in [0, 1]."""
    return {"r": float(r), "g": float(g), "b": float(b), "a": float(a)}


# matplotlib's viridis at 0, 1/8, …, 1 (sRGB), so the scene's colours read like the
# `statics --plot` picture without depending on matplotlib.
_VIRIDIS = np.array([
    (0.267004, 0.004874, 0.329415), (0.282327, 0.140926, 0.457517),
    (0.253935, 0.265254, 0.529983), (0.206756, 0.371758, 0.553117),
    (0.163625, 0.471133, 0.558148), (0.127568, 0.566949, 0.550556),
    (0.134692, 0.658636, 0.517649), (0.266941, 0.748751, 0.440573),
    (0.477504, 0.821444, 0.318195), (0.741388, 0.873449, 0.149561),
    (0.993248, 0.906157, 0.143936),
])
_VIRIDIS_X = np.linspace(0.0, 1.0, len(_VIRIDIS))
SLACK_RGB = (0.6, 0.6, 0.6)
"""Colour of a slack element."""


def tension_rgb(tension_N: FloatArray, scale_max_N: float) -> FloatArray:
    """Viridis colours of tensions over ``[0, scale_max_N]``, shape (n, 3).

    Tensions above the scale take its top colour.
    """
    if not scale_max_N > 0.0:
        raise ValueError(f"the tension scale must be > 0 N, got {scale_max_N}")
    x = np.clip(np.asarray(tension_N, dtype=float) / scale_max_N, 0.0, 1.0)
    return np.column_stack([np.interp(x, _VIRIDIS_X, _VIRIDIS[:, k]) for k in range(3)])


@dataclass(frozen=True)
class Solid:
    """A body's plate or the carpal as a solid: a cylinder (round section) or a box.

    Attributes
    ----------
    body : str
    shape : str
        ``"cylinder"`` or ``"cube"``.
    centre_m : ndarray, shape (3,)
        World position of its centre [m].
    q_wxyz : ndarray, shape (4,)
        Its orientation; its own z axis is the body's.
    size_m : ndarray, shape (3,)
        Extent along its x, y, z [m] (a cylinder: diameter, diameter, height).
    """

    body: str
    shape: str
    centre_m: FloatArray
    q_wxyz: FloatArray
    size_m: FloatArray


@dataclass(frozen=True)
class WristPicture:
    """What one drawn equilibrium consists of (SI units, world = forearm frame).

    Attributes
    ----------
    element_names, element_kinds : tuple of str
        Per element, in configuration order (``"tendon"`` or ``"spring"``).
    ends_m : ndarray, shape (E, 2, 3)
        World positions of both ends of every element [m].
    tensions_N : ndarray, shape (E,)
    slack : ndarray of bool, shape (E,)
    node_names : tuple of str
    node_bodies : tuple of str
    nodes_m : ndarray, shape (N, 3)
        World positions of the nodes [m].
    solids : tuple of Solid
        The two plates and the carpal, from the contact shapes (empty without them).
    contacts_m : ndarray, shape (C, 3)
        Contact points that carry load [m].
    palm_position_m : ndarray, shape (3,)
    palm_quaternion_wxyz : ndarray, shape (4,)
    """

    element_names: tuple[str, ...]
    element_kinds: tuple[str, ...]
    ends_m: FloatArray
    tensions_N: FloatArray
    slack: NDArray[np.bool_]
    node_names: tuple[str, ...]
    node_bodies: tuple[str, ...]
    nodes_m: FloatArray
    solids: tuple[Solid, ...]
    contacts_m: FloatArray
    palm_position_m: FloatArray
    palm_quaternion_wxyz: FloatArray


# Sizes of the drawn primitives [m]: a wrist of 50 mm plates.
_TENDON_THICKNESS_M = 0.0012
_SPRING_THICKNESS_M = 0.0006
_NODE_DIAMETER_M = 0.0025
_CONTACT_DIAMETER_M = 0.003
_AXIS_LENGTH_M = 0.012
_SOLID_ALPHA = 0.25  # the plates and the carpal are see-through: the elements show
_BODY_RGB = {"forearm": (0.45, 0.45, 0.5), "palm": (0.2, 0.45, 0.85),
             "carpal": (0.55, 0.35, 0.2)}
_CONTACT_RGB = (0.9, 0.1, 0.1)
# The palm frame's x, y, z axes as arrows (+x of each arrow's pose), and the rotation
# that turns +x into each axis: identity, +90° about z, −90° about y.
_AXES = (((1.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)),
         ((0.0, 0.8, 0.0), (np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5))),
         ((0.0, 0.3, 1.0), (np.sqrt(0.5), 0.0, -np.sqrt(0.5), 0.0)))


def _points(p: FloatArray) -> list[dict[str, float]]:
    return [{"x": float(a), "y": float(b), "z": float(c)} for a, b, c in p.tolist()]


def _line(kind: int, points: FloatArray, thickness_m: float, rgba: dict[str, float],
          colors: list[dict[str, float]] | None = None) -> dict[str, Any]:
    return {"type": kind, "pose": _IDENTITY, "thickness": thickness_m,
            "scale_invariant": False, "points": _points(points), "color": rgba,
            "colors": colors or [], "indices": []}


def _sphere(p: Any, diameter_m: float, rgba: dict[str, float]) -> dict[str, Any]:
    return {"pose": {"position": vector3(p), "orientation": _IDENTITY["orientation"]},
            "size": {"x": diameter_m, "y": diameter_m, "z": diameter_m}, "color": rgba}


def wrist_entity(picture: WristPicture, t_ns: int, entity_id: str, *,
                 tension_scale_N: float, alpha: float = 1.0,
                 metadata: dict[str, str] | None = None) -> dict[str, Any]:
    """A ``foxglove.SceneEntity`` drawing one equilibrium in the forearm frame.

    ``lines[0]`` holds the tendons and ``lines[1]`` the springs, each element one
    segment of a line list in configuration order, coloured by its tension over
    ``[0, tension_scale_N]`` (viridis; slack elements grey).  The plates and the carpal
    are see-through ``cylinders`` (round section) or ``cubes`` (square), coloured by
    body.  ``spheres`` are the nodes (coloured by body) followed by the contact points
    that carry load (red); ``arrows`` are the palm frame's x, y and z axes (red,
    green, blue).  ``metadata`` gets every element's tension
    (``<name>_tension_N``) after the caller's keys.

    Parameters
    ----------
    picture : WristPicture
    t_ns : int
        Timestamp [ns].
    entity_id : str
    tension_scale_N : float
        Tension drawn in the top colour [N], > 0.
    alpha : float
        Opacity of everything drawn, in (0, 1].
    metadata : dict of str, optional
        Extra key–value pairs shown with the entity.
    """
    if not 0.0 < alpha <= 1.0:
        raise ValueError(f"alpha must lie in (0, 1], got {alpha}")
    rgb = tension_rgb(picture.tensions_N, tension_scale_N)
    rgb[picture.slack] = SLACK_RGB
    lines = []
    for kind, thickness in (("tendon", _TENDON_THICKNESS_M), ("spring", _SPRING_THICKNESS_M)):
        idx = [e for e, k in enumerate(picture.element_kinds) if k == kind]
        colors = [color(*rgb[e], alpha) for e in idx for _ in (0, 1)]
        lines.append(_line(LINE_LIST, picture.ends_m[idx].reshape(-1, 3), thickness,
                           color(*rgb[idx[0]], alpha) if idx else color(0, 0, 0, alpha),
                           colors))
    cylinders, cubes = [], []
    for solid in picture.solids:
        prim = {"pose": pose(solid.centre_m, solid.q_wxyz), "size": vector3(solid.size_m),
                "color": color(*_BODY_RGB.get(solid.body, SLACK_RGB), _SOLID_ALPHA * alpha)}
        if solid.shape == "cylinder":
            cylinders.append({**prim, "bottom_scale": 1.0, "top_scale": 1.0})
        else:
            cubes.append(prim)
    spheres = [_sphere(p, _NODE_DIAMETER_M, color(*_BODY_RGB.get(b, SLACK_RGB), alpha))
               for p, b in zip(picture.nodes_m, picture.node_bodies, strict=True)]
    spheres += [_sphere(p, _CONTACT_DIAMETER_M, color(*_CONTACT_RGB, alpha))
                for p in picture.contacts_m]
    q = picture.palm_quaternion_wxyz
    arrows = [{"pose": {"position": vector3(picture.palm_position_m),
                        "orientation": quaternion(quaternion_multiply(q, turn))},
               "shaft_length": 0.75 * _AXIS_LENGTH_M, "shaft_diameter": 0.0008,
               "head_length": 0.25 * _AXIS_LENGTH_M, "head_diameter": 0.002,
               "color": color(*rgb_axis, alpha)} for rgb_axis, turn in _AXES]
    meta = dict(metadata or {})
    meta.update({f"{n}_tension_N": f"{t:.4f}"
                 for n, t in zip(picture.element_names, picture.tensions_N.tolist(),
                                 strict=True)})
    return {"timestamp": time(t_ns), "frame_id": "forearm", "id": entity_id,
            "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False,
            "metadata": [{"key": k, "value": v} for k, v in meta.items()],
            "arrows": arrows, "cubes": cubes, "spheres": spheres, "cylinders": cylinders,
            "lines": lines, "triangles": [], "texts": [], "models": []}


def scene_update(entities: list[dict[str, Any]]) -> dict[str, Any]:
    """A ``foxglove.SceneUpdate`` that adds or replaces ``entities`` (no deletions)."""
    return {"deletions": [], "entities": entities}
