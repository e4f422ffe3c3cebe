"""The paper's Figures 5, 6, 7, 9 and 10 drawn on the model (``wristctl paper --plot``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wristctl.figures import pyplot, save
from wristctl.figures.equilibrium import draw_equilibrium
from wristctl.paper import TARGET_BY_KEY, Reproduction


def _paper(key: str) -> float:
    """The paper's value of a target, in the target's unit."""
    return TARGET_BY_KEY[key].paper


def paper_figures(rep: Reproduction, directory: Path) -> list[Path]:
    """Fig. 5/6/7/9/10-style PNGs of a reproduction in ``directory`` (created); returns
    the paths.  The paper's values drawn beside the model's are :data:`~wristctl.paper.TARGETS`.
    """
    plt = pyplot()
    directory.mkdir(parents=True, exist_ok=True)
    out = []
    v = rep.values

    fig = plt.figure(figsize=(12, 5.6))
    tmax = max(float(rep.single.tensions.max()), float(rep.double.tensions.max()))
    for k, (eq, name) in enumerate(((rep.single, "single"), (rep.double, "double"))):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        sm = draw_equilibrium(ax, eq, tension_max_N=tmax, title=(
            f"{name} antagonistic limit: {v[f'{name}_limit_deg']:.2f} deg "
            f"(paper {_paper(f'{name}_limit_deg'):g})"))
        ax.view_init(elev=12, azim=-60 if k == 0 else -15)
    fig.subplots_adjust(left=0.02, right=0.88, top=0.9, bottom=0.05, wspace=0.1)
    fig.colorbar(sm, cax=fig.add_axes((0.91, 0.2, 0.015, 0.6)), label="tension [N]")
    out.append(save(fig, directory / "fig5_limits.png"))

    c = rep.cone
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.plot(c.centre_m[:, 0] * 1e3, c.centre_m[:, 1] * 1e3, ".-")
    ax.set_aspect("equal")
    ax.set_xlabel("palm centre x [mm]")
    ax.set_ylabel("palm centre y [mm]")
    ax.set_title(f"cone of eq. 9: palm-centre trace (height std "
                 f"{v['cone_height_std_mm']:.3f} mm)", fontsize=9)
    ax.grid(True, alpha=0.3)
    out.append(save(fig, directory / "fig6_cone_trace.png", tight=True))

    fig, ax = plt.subplots(figsize=(7, 4))
    for i, name in enumerate(("Q_w", "Q_x", "Q_y", "Q_z (twist)")):
        ax.plot(c.time_s, c.quaternions[:, i], label=name)
    ax.set_xlabel("time [s] (f = 2 rad/s, quasi-static)")
    ax.set_ylabel("palm quaternion")
    ax.set_title(f"cone: deflection {v['cone_deflection_deg']:.2f} ± "
                 f"{v['cone_deflection_std_deg']:.2f} deg (paper "
                 f"{_paper('cone_deflection_deg'):g} ± {_paper('cone_deflection_std_deg'):g})",
                 fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    out.append(save(fig, directory / "fig7_quaternion.png", tight=True))

    s, big = rep.sweep, rep.sweep_large_load
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    q = s.rest_length_m * 1e3
    a1.plot(q, s.axial_N_per_m, "o-", label=f"model, {s.load_N:g} N")
    a1.plot(q, big.axial_N_per_m, "o:", label=f"model, {big.load_N:g} N")
    a1.plot([35, 10], [_paper("axial_35_N_per_m"), _paper("axial_10_N_per_m")], "s--",
            label="paper (N/cm read)")
    a1.set_ylabel("axial stiffness [N/m]")
    a2.plot(q, s.radial_x_N_per_m, "o-", label=f"model, x, {s.load_N:g} N")
    a2.plot(q, s.radial_diag_N_per_m, "^:", label=f"model, 45 deg, {s.load_N:g} N")
    a2.plot(q, big.radial_x_N_per_m, "o:", label=f"model, x, {big.load_N:g} N")
    a2.plot([35, 10], [_paper("radial_35_N_per_m"), _paper("radial_10_N_per_m")], "s--",
            label="paper (N/cm read)")
    a2.set_ylabel("radial stiffness [N/m]")
    a2.set_yscale("log")
    for a in (a1, a2):
        a.set_xlabel("tendon rest length [mm]")
        a.invert_xaxis()
        a.legend(fontsize=8)
        a.grid(True, alpha=0.3)
    fig.suptitle("stiffness at the palm centre against rest length (Fig. 9)", fontsize=10)
    out.append(save(fig, directory / "fig9_stiffness.png", tight=True))

    r = rep.rom
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(r.radial_N_per_m, np.degrees(r.rom_rad), "o-", label="model")
    for k, rom, b in zip(r.radial_N_per_m, np.degrees(r.rom_rad), r.binding, strict=True):
        ax.annotate(b, (k, rom), fontsize=6, xytext=(3, 3), textcoords="offset points")
    ax.plot([250, 1300], [_paper("rom_at_250_deg"), _paper("rom_at_1300_deg")], "s--",
            label="paper Fig. 10")
    ax.set_xscale("log")
    ax.set_xlabel("radial stiffness [N/m]")
    ax.set_ylabel("range of motion [deg]")
    ax.set_title("ROM against radial stiffness (Fig. 10)", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    out.append(save(fig, directory / "fig10_rom_stiffness.png", tight=True))
    return out
