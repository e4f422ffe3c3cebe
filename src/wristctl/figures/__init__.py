"""Every figure wristctl draws, in one place; matplotlib is imported only here
(the ``plot`` extra, ``pip install 'wristctl[plot]'``).

* :mod:`wristctl.figures.run` — a recorded run, Figures 13/14 style (``wristctl plot``,
  ``run --plot``);
* :mod:`wristctl.figures.equilibrium` — one equilibrium in 3D (``statics --plot``),
  also drawn into the paper's Figure 5;
* :mod:`wristctl.figures.paper` — the paper's Figures 5, 6, 7, 9 and 10 on the model
  (``paper --plot``);
* :mod:`wristctl.figures.workspace` — the workspace documents (``workspace --plot``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from wristctl.errors import InputError

PLOT_EXTRA_HINT = "pip install 'wristctl[plot]' (or '.[plot]' in a clone)"
"""How to install what the figures need."""


class PlotError(InputError):
    """A figure cannot be drawn: matplotlib is missing (bad set-up, said how to fix)."""


def pyplot() -> Any:
    """matplotlib's ``pyplot`` on the non-interactive Agg backend (files only).

    Raises
    ------
    PlotError
        matplotlib is not installed (the message says how to install it).
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:
        raise PlotError(f"plotting needs matplotlib: {PLOT_EXTRA_HINT}") from exc
    return plt


def save(fig: Any, path: Path, *, dpi: int = 110, tight: bool = False) -> Path:
    """Write ``fig`` to ``path`` (the format from its suffix), close it, return the path.

    ``tight`` applies matplotlib's tight layout first (figures not built with a
    constrained layout).
    """
    if tight:
        fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
    return path
