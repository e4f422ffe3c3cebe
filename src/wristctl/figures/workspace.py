"""The figure of a ``wristctl workspace`` document (``workspace --plot``)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from wristctl.figures import pyplot, save


def workspace_figure(doc: dict[str, Any], path: Path) -> Path:
    """Draw a ``workspace`` document (``tradeoff``, ``tilt_range`` or a stiffness range)
    into ``path`` (the format from its suffix); returns the path."""
    fig, ax = pyplot().subplots(figsize=(6.4, 4.4))
    if doc["kind"] == "tradeoff":
        for (name, rows), color in zip(doc["curves"].items(), ("C0", "C1"), strict=True):
            t = np.array([math.degrees(r["tilt_rad"]) for r in rows])
            lo = np.array([np.nan if r["k_min_N_per_m"] is None else r["k_min_N_per_m"]
                           for r in rows])
            hi = np.array([np.nan if r["k_max_N_per_m"] is None else r["k_max_N_per_m"]
                           for r in rows])
            ax.fill_between(t, lo, hi, color=color, alpha=0.25, label=f"reachable ({name})")
            ax.plot(t, hi, color=color)
            ax.plot(t, lo, color=color, linestyle="--")
        ax.set_yscale("log")
        ax.set_xlabel("tilt [deg]")
        ax.set_ylabel("radial stiffness [N/m]")
        ax.set_title("Range of motion vs radial stiffness")
        ax.legend()
    elif doc["kind"] == "tilt_range":
        a = [r["direction_deg"] for r in doc["directions"]]
        t = [0.0 if r["max_tilt_rad"] is None else math.degrees(r["max_tilt_rad"])
             for r in doc["directions"]]
        ax.plot(a, t, "o-")
        ax.set_xlabel("direction [deg]")
        ax.set_ylabel("largest tilt [deg]")
        ax.set_title(f"Reachable tilt at {doc['radial_stiffness_N_per_m']:.4g} N/m")
    else:
        lo, hi = doc["k_min_N_per_m"], doc["k_max_N_per_m"]
        if lo is not None:
            ax.barh([0], [hi - lo], left=[lo])
        ax.set_xscale("log")
        ax.set_yticks([])
        ax.set_xlabel("radial stiffness [N/m]")
        ax.set_title(f"Stiffness range at tilt {np.degrees(doc['tilt_rad']).round(2).tolist()} deg")
    return save(fig, path, dpi=120, tight=True)
