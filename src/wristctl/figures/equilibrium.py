"""A 3D picture of an equilibrium: bodies, elements coloured by tension, active contacts."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from wristctl.figures import pyplot, save
from wristctl.statics.model import EquilibriumResult


def draw_equilibrium(ax: Any, eq: EquilibriumResult, *, title: str | None = None,
                     tension_max_N: float | None = None) -> Any:
    """Draw ``eq`` into a 3D axes (mm); returns the ScalarMappable of the tension colours.

    Tendons are solid lines, springs dashed, both coloured by tension (slack grey);
    the plate outlines (a through-opening's rim dotted) and the carpal's end outlines
    are drawn from the contact shapes when the configuration has them; contact points
    that carry load are red crosses.
    """
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    doc = eq.to_json()
    tensions = np.array([el["tension_N"] for el in doc["elements"]])
    norm = Normalize(0.0, tension_max_N or max(float(tensions.max()), 1e-9))
    cmap = pyplot().get_cmap("viridis")
    for el in doc["elements"]:
        a, b = (np.array(p) * 1e3 for p in el["endpoints_world_m"])
        colour = "0.75" if el["slack"] else cmap(norm(el["tension_N"]))
        style = "-" if el["kind"] == "tendon" else "--"
        ax.plot(*np.column_stack((a, b)), style, color=colour,
                lw=2.2 if el["kind"] == "tendon" else 1.0)
    _draw_outlines(ax, eq)
    cs = eq.model.geometry.contacts
    if cs.size:
        active = eq.contact_forces > 0.0
        if np.any(active):
            p = eq.contact_points_world()[active] * 1e3
            ax.scatter(p[:, 0], p[:, 1], p[:, 2], color="red", marker="x", s=40,
                       label="active contact")
            ax.legend(loc="upper left", fontsize=7)
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    _equal_axes(ax, doc)
    if title:
        ax.set_title(title, fontsize=9)
    return ScalarMappable(norm=norm, cmap=cmap)


def _draw_outlines(ax: Any, eq: EquilibriumResult) -> None:
    from wristctl.statics.contact import section_points

    spec = eq.model.config.contact
    if spec is None:
        return
    geom = eq.model.geometry

    def pose(body: str) -> tuple[np.ndarray, np.ndarray]:
        if body not in geom.free_bodies:
            return np.zeros(3), np.eye(3)
        i = geom.free_bodies.index(body)
        return eq.positions[i], eq.rotations[i]

    n = 48 if spec.section == "round" else 4
    for plate in spec.plates:
        r, R = pose(plate.body)
        for z in (plate.inner_face_z_m, plate.outer_face_z_m):
            p = section_points(spec.section, plate.width_m, z, n, plate.corner_angle_deg)
            w = (r + p @ R.T) * 1e3
            w = np.vstack((w, w[:1]))
            ax.plot(w[:, 0], w[:, 1], w[:, 2], color="0.35", lw=1.0)
            if plate.opening_diameter_m > 0.0:  # a through-opening: its rim on each face
                p = section_points("round", plate.opening_diameter_m, z, 48)
                w = (r + p @ R.T) * 1e3
                w = np.vstack((w, w[:1]))
                ax.plot(w[:, 0], w[:, 1], w[:, 2], color="0.35", lw=0.8, ls=":")
    c = spec.carpal
    r, R = pose(c.body)
    for z in (-0.5 * c.height_m, 0.5 * c.height_m):
        p = section_points(spec.section, c.width_m, z, n, c.corner_angle_deg)
        w = (r + p @ R.T) * 1e3
        w = np.vstack((w, w[:1]))
        ax.plot(w[:, 0], w[:, 1], w[:, 2], color="saddlebrown", lw=1.2)


def _equal_axes(ax: Any, doc: dict[str, Any]) -> None:
    pts = np.array([p for el in doc["elements"] for p in el["endpoints_world_m"]]) * 1e3
    centre = 0.5 * (pts.max(axis=0) + pts.min(axis=0))
    half = 0.5 * float((pts.max(axis=0) - pts.min(axis=0)).max()) + 10.0
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)


def plot_equilibrium(eq: EquilibriumResult, path: str | Path, title: str | None = None) -> Path:
    """Write the 3D picture of one equilibrium to an image file (format from its suffix)."""
    fig = pyplot().figure(figsize=(6, 5.5))
    ax = fig.add_subplot(projection="3d")
    sm = draw_equilibrium(ax, eq, title=title)
    fig.colorbar(sm, ax=ax, shrink=0.6, label="tension [N]")
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    return save(fig, out)
