"""The wrist in 3D from a recording: the statics at recorded motor positions.

:func:`scene_rows` picks the telemetry rows the 3D scene is drawn at (decimation to
a stated rate: every drawn sample costs a statics solve), :func:`solve_rows` solves
the controller's model there, warm-started from the previous sample, and
:func:`picture` turns one equilibrium into the :class:`~wristctl.export.foxglove.WristPicture`
that :func:`~wristctl.export.foxglove.wrist_entity` draws.  SI units, the forearm
frame is the world (README *Conventions*).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from wristctl.errors import EquilibriumError
from wristctl.export.foxglove import Solid, WristPicture
from wristctl.kinematics.actuation import ActuationMap
from wristctl.statics import WristModel
from wristctl.statics.model import EquilibriumResult
from wristctl.statics.rotations import quaternion_from_matrix, quaternion_multiply

FloatArray = NDArray[np.float64]


def scene_rows(t_s: FloatArray, rate_hz: float) -> NDArray[np.intp]:
    """Indices of the rows the scene is drawn at: the first row at or after each tick
    of a ``rate_hz`` grid starting at the first row (every row when the recording's own
    rate is lower).

    Parameters
    ----------
    t_s : ndarray, shape (n,)
        Row times [s], non-decreasing.
    rate_hz : float
        Scene rate [Hz], > 0.

    Returns
    -------
    ndarray of int, increasing
    """
    if not (rate_hz > 0.0 and math.isfinite(rate_hz)):
        raise ValueError(f"the scene rate must be a finite number > 0 Hz, got {rate_hz}")
    t = np.asarray(t_s, dtype=float)
    if t.size == 0:
        return np.zeros(0, dtype=np.intp)
    # Grid slot of each row; a row is drawn when it is the first of its slot.  The
    # tolerance keeps a row that lands on a tick up to rounding in that tick's slot.
    slot = np.floor((t - t[0]) * rate_hz + 1e-9).astype(np.int64)
    first = np.concatenate(([True], slot[1:] != slot[:-1]))
    return np.flatnonzero(first)


def element_ends(eq: EquilibriumResult) -> FloatArray:
    """World positions of both ends of every element [m], shape (E, 2, 3)."""
    geom = eq.model.geometry
    pos = np.vstack((eq.positions, np.zeros((1, 3))))
    rot = np.concatenate((eq.rotations, np.eye(3)[None]), axis=0)
    ends = pos[geom.end_body] + np.einsum("nij,nj->ni", rot[geom.end_body], geom.end_local)
    E = geom.n_elements
    return np.stack((ends[:E], ends[E:]), axis=1)


def _body_pose(eq: EquilibriumResult, body: str) -> tuple[FloatArray, FloatArray]:
    geom = eq.model.geometry
    if body not in geom.free_bodies:
        return np.zeros(3), np.eye(3)
    i = geom.free_bodies.index(body)
    return eq.positions[i], eq.rotations[i]


def _solid(eq: EquilibriumResult, body: str, shape: str, z_m: float, width_m: float,
           height_m: float, corner_angle_deg: float) -> Solid:
    """A body's cross-section (``width_m``, round or square) extruded over ``height_m``
    about body-frame height ``z_m``."""
    r, R = _body_pose(eq, body)
    q = quaternion_from_matrix(R)
    if shape == "cube":  # a box's corners sit at 45° from its x axis
        half = 0.5 * math.radians(corner_angle_deg - 45.0)
        q = quaternion_multiply(q, (math.cos(half), 0.0, 0.0, math.sin(half)))
    return Solid(body, shape, r + R @ np.array([0.0, 0.0, z_m]), np.asarray(q, dtype=float),
                 np.array([width_m, width_m, height_m]))


def picture(eq: EquilibriumResult) -> WristPicture:
    """What :func:`~wristctl.export.foxglove.wrist_entity` draws of one equilibrium."""
    model = eq.model
    config = model.config
    geom = model.geometry
    nodes = []
    for node in config.nodes:
        r, R = _body_pose(eq, node.body)
        nodes.append(r + R @ np.asarray(node.position_m))
    solids: list[Solid] = []
    spec = config.contact
    contacts = np.zeros((0, 3))
    if spec is not None:
        shape = "cylinder" if spec.section == "round" else "cube"
        for plate in spec.plates:
            mid = 0.5 * (plate.inner_face_z_m + plate.outer_face_z_m)
            solids.append(_solid(eq, plate.body, shape, mid, plate.width_m, plate.thickness_m,
                                 plate.corner_angle_deg))
        c = spec.carpal
        solids.append(_solid(eq, c.body, shape, 0.0, c.width_m, c.height_m,
                             c.corner_angle_deg))
        if geom.contacts.size:
            contacts = eq.contact_points_world()[eq.contact_forces > 0.0]
    return WristPicture(
        element_names=geom.element_names, element_kinds=geom.element_kinds,
        ends_m=element_ends(eq), tensions_N=np.array(eq.tensions, dtype=float),
        slack=np.array(eq.slack, dtype=bool),
        node_names=tuple(n.name for n in config.nodes),
        node_bodies=tuple(n.body for n in config.nodes), nodes_m=np.array(nodes),
        solids=tuple(solids), contacts_m=np.asarray(contacts, dtype=float),
        palm_position_m=eq.palm_position, palm_quaternion_wxyz=eq.palm_quaternion)


def solve_rows(model: WristModel, actuation: ActuationMap, joints: FloatArray,
               progress: Callable[[int], None] | None = None
               ) -> list[EquilibriumResult | None]:
    """The model's equilibrium at each row of motor positions, warm-started in order.

    Parameters
    ----------
    model, actuation
        The controller's model of the recording and its actuation map.
    joints : ndarray, shape (n, 3)
        ``(θ1 [rad], θ2 [rad], d3 [m])``; a row with a NaN (not received yet) has no
        equilibrium.
    progress : callable, optional
        Called with the number of rows done, after each row.

    Returns
    -------
    list of EquilibriumResult or None
        None where the row has no motor positions or the model has no equilibrium
        there (the next row then starts cold).
    """
    out: list[EquilibriumResult | None] = []
    start = None
    for i, j in enumerate(np.asarray(joints, dtype=float)):
        eq = None
        if np.all(np.isfinite(j)):
            try:
                eq = model.equilibrium(actuation.rest_lengths_from_motors(j), start=start)
            except EquilibriumError:
                eq = None
        start = eq
        out.append(eq)
        if progress is not None:
            progress(i + 1)
    return out
