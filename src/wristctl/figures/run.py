"""Figures of a recorded run in the style of the paper's Figures 13 and 14.

Reads ``telemetry.csv`` (:func:`wristctl.recordings.read_telemetry`) and draws, as PNG files:

* ``displacement.png`` — palm x, y, z displacement [mm] against time;
* ``rotation.png`` — palm rotation about x and y [deg] against time;
* ``track_xy.png`` — the palm's x–y track (Figure 14).

Commanded values are dashed, measured ones (the pose source) solid, as in the
paper, and the controller's model at the motor positions the drives reported dotted
(what the model predicts the rig did: the paper's simulation curve; drawn when the
recording's ``summary.json`` names its calibration and mount), over a panel of the
error commanded − measured; every figure is titled with
the scene, the run's date and its calibration (:func:`run_label`).  Displacements are
relative to the first commanded position.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wristctl.figures import pyplot, save
from wristctl.recordings import RecordingFormatError, read_telemetry, run_label
from wristctl.statics.rotations import swing_twist


def _tilts(qw: np.ndarray, qx: np.ndarray, qy: np.ndarray, qz: np.ndarray) -> np.ndarray:
    out = np.full((len(qw), 2), np.nan)
    for i in range(len(qw)):
        if np.isfinite(qw[i]):
            out[i] = np.degrees(swing_twist([qw[i], qx[i], qy[i], qz[i]])[0])
    return out


# Smallest y range drawn [mm or deg]: a flat trace stays flat instead of matplotlib
# stretching 1e-14 mm of numerical noise across the whole panel.
_MIN_SPAN = 1.0
_MIN_ERROR_SPAN = 0.02
_COLOURS = ("tab:red", "tab:green", "tab:blue")


def _first_finite_row(columns: np.ndarray) -> int:
    ok = np.flatnonzero(np.all(np.isfinite(columns), axis=1))
    if not ok.size:
        raise RecordingFormatError("the recording has no row with a commanded pose")
    return int(ok[0])


def _pose_rows(pose_t: np.ndarray) -> np.ndarray:
    """Rows where a new pose sample arrived (each sample once)."""
    finite = np.isfinite(pose_t)
    new = finite & np.concatenate(([True], pose_t[1:] != pose_t[:-1]))
    return np.flatnonzero(new)


def _commanded_at(t: np.ndarray, cmd: np.ndarray, when: np.ndarray) -> np.ndarray:
    """Commanded values (columns of ``cmd`` over ``t``) interpolated at times ``when``."""
    out = np.full((len(when), cmd.shape[1]), np.nan)
    for k in range(cmd.shape[1]):
        ok = np.isfinite(cmd[:, k]) & np.isfinite(t)
        if ok.sum() >= 2:
            out[:, k] = np.interp(when, t[ok], cmd[ok, k], left=np.nan, right=np.nan)
    return out


def _at_least(ax: object, span: float, which: str = "y") -> None:
    """Widen the ``which`` limits of ``ax`` around their centre to at least ``span``."""
    get, set_ = getattr(ax, f"get_{which}lim"), getattr(ax, f"set_{which}lim")
    lo, hi = get()
    if hi - lo < span:
        c = 0.5 * (lo + hi)
        set_(c - 0.5 * span, c + 0.5 * span)


def _legend_outside(ax: object) -> None:
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,  # type: ignore[attr-defined]
              fontsize="small")


def _time_figure(plt: object, label: str, what: str, t: np.ndarray, cmd: np.ndarray,
                 meas: np.ndarray, err_t: np.ndarray, err: np.ndarray, names: list[str],
                 unit: str, model: np.ndarray | None = None) -> object:
    """Commanded (dashed), measured (solid) and model (dotted, at ``err_t``) traces over
    an error panel."""
    fig, (ax, ax_err) = plt.subplots(  # type: ignore[attr-defined]
        2, 1, sharex=True, figsize=(9.0, 5.6), height_ratios=(3.0, 1.4), layout="constrained")
    for k, name in enumerate(names):
        ax.plot(t, cmd[:, k], "--", color=_COLOURS[k], label=f"{name} commanded")
        ax.plot(t, meas[:, k], "-", color=_COLOURS[k], label=f"{name} measured")
        if model is not None:
            ax.plot(err_t, model[:, k], ":", color=_COLOURS[k], linewidth=1.6,
                    label=f"{name} model at measured motors")
        ax_err.plot(err_t, err[:, k], "-", color=_COLOURS[k], label=name)
    ax.set(ylabel=f"palm {what} [{unit}]", title=what)
    ax_err.axhline(0.0, color="0.6", linewidth=0.6)
    ax_err.set(xlabel="time [s]", ylabel=f"error [{unit}]",
               title="error: commanded − measured (at each pose sample)")
    _at_least(ax, _MIN_SPAN)
    _at_least(ax_err, _MIN_ERROR_SPAN)
    _legend_outside(ax)
    _legend_outside(ax_err)
    fig.suptitle(label, fontsize="medium")
    return fig


def plot_recording(directory: str | Path) -> list[Path]:
    """Draw the figures of a recorded run into its folder; returns the PNG paths.

    Each figure is titled with the run (:func:`run_label`).  ``displacement.png`` and
    ``rotation.png`` put the commanded (dashed) and measured (solid) traces over a
    panel of the error, commanded − measured, at each pose sample (the commanded
    value interpolated to the sample's capture time); ``track_xy.png`` is the x-y
    track.  Legends sit beside the axes, and no axis spans less than 1 mm or 1 deg
    (0.02 for errors), so that numerical noise is not drawn as motion.

    Raises
    ------
    RecordingFormatError
        No, a truncated or a malformed ``telemetry.csv``, missing columns, or an
        unreadable ``summary.json``.
    PlotError
        matplotlib is not installed.
    """
    d = Path(directory)
    data = read_telemetry(d / "telemetry.csv")
    needed = ("t_s", "cmd_px_m", "cmd_qw", "palm_px_m", "palm_qw")
    missing = [c for c in needed if c not in data]
    if missing:
        raise RecordingFormatError(f"{d / 'telemetry.csv'} lacks columns {missing}")
    plt = pyplot()
    label = run_label(d)
    t = data["t_s"]
    cmd_p = np.stack([data[f"cmd_p{a}_m"] for a in "xyz"], axis=1)
    origin = cmd_p[_first_finite_row(cmd_p)]
    cmd_p = (cmd_p - origin) * 1e3
    meas_p = (np.stack([data[f"palm_p{a}_m"] for a in "xyz"], axis=1) - origin) * 1e3
    cmd_r = _tilts(*(data[f"cmd_q{c}"] for c in "wxyz"))
    meas_r = _tilts(*(data[f"palm_q{c}"] for c in "wxyz"))
    rows = _pose_rows(data["pose_t_s"]) if "pose_t_s" in data else np.arange(len(t))
    pose_t = data["pose_t_s"][rows] if "pose_t_s" in data else t
    paths = []
    model_p, model_r = _model_traces(d, data, rows, origin)

    fig = _time_figure(plt, label, "displacement", t, cmd_p, meas_p, pose_t,
                       _commanded_at(t, cmd_p, pose_t) - meas_p[rows], list("xyz"), "mm",
                       model_p)
    paths.append(save(fig, d / "displacement.png"))

    fig = _time_figure(plt, label, "rotation", t, cmd_r, meas_r, pose_t,
                       _commanded_at(t, cmd_r, pose_t) - meas_r[rows],
                       ["about x", "about y"], "deg", model_r)
    paths.append(save(fig, d / "rotation.png"))

    fig, ax = plt.subplots(figsize=(6.6, 5.0), layout="constrained")
    ax.plot(meas_p[:, 0], meas_p[:, 1], "-", color="tab:blue", label="measured")
    ax.plot(cmd_p[:, 0], cmd_p[:, 1], "--", color="0.2", linewidth=0.9, label="commanded")
    ax.set(xlabel="x [mm]", ylabel="y [mm]", title="palm x-y track")
    _square_limits(ax, _MIN_SPAN)
    _legend_outside(ax)
    fig.suptitle(label, fontsize="medium")
    paths.append(save(fig, d / "track_xy.png"))
    return paths


def _model_traces(d: Path, data: dict[str, np.ndarray], rows: np.ndarray, origin: np.ndarray
                  ) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The model's palm displacement [mm] and tilt [deg] at the pose rows, from the
    motor positions the drives reported; (None, None) without what it needs."""
    fb = ("fb_m1_rad", "fb_m2_rad", "fb_m3_m")
    if not (d / "summary.json").is_file() or any(c not in data for c in fb):
        return None, None
    from wristctl.observations import model_for_recording, model_prediction

    try:
        model, actuation = model_for_recording(d)
    except (OSError, ValueError, KeyError, TypeError):
        return None, None  # an older or foreign summary: draw without the model
    joints = np.stack([data[c][rows] for c in fb], axis=1)
    p, q = model_prediction(model, actuation, joints)
    return (p - origin) * 1e3, _tilts(*q.T)


def _square_limits(ax: object, span: float) -> None:
    """Equal scales on x and y, spanning at least ``span`` on both."""
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()  # type: ignore[attr-defined]
    half = 0.5 * max(x1 - x0, y1 - y0, span)
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    ax.set_xlim(cx - half, cx + half)  # type: ignore[attr-defined]
    ax.set_ylim(cy - half, cy + half)  # type: ignore[attr-defined]
    ax.set_aspect("equal", adjustable="box")  # type: ignore[attr-defined]
