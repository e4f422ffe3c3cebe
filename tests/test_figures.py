"""Plots of a recording: titled, with an error panel, legends beside the data, and no
numerical noise drawn as motion; bad telemetry is a one-line error."""

from __future__ import annotations

import json

import numpy as np
import pytest

from wristctl.cli import main

pytest.importorskip("matplotlib")
_HEADER = ("t_s,state,segment,dwell,cmd_px_m,cmd_py_m,cmd_pz_m,cmd_qw,cmd_qx,cmd_qy,cmd_qz,"
           "pose_t_s,palm_px_m,palm_py_m,palm_pz_m,palm_qw,palm_qx,palm_qy,palm_qz")


def _recording(folder, rows: int = 60, noise_m: float = 1e-14, summary: dict | None = None,
               lag_x_m: float = 0.0):
    """A still palm whose poses carry only rounding-level noise (seeded); from the pose
    sample at 0.3 s on the measured x falls ``lag_x_m`` short of the command."""
    rng = np.random.default_rng(7)
    lines = [_HEADER]
    for i in range(rows):
        t = 0.01 * i
        cmd = np.array([0.0, 0.0, 0.030]) + rng.normal(0.0, noise_m, 3)
        pose_t = 0.03 * (i // 3)
        meas = np.array([0.0, 0.0, 0.030]) + rng.normal(0.0, noise_m, 3)
        meas[0] -= lag_x_m if pose_t >= 0.3 - 1e-9 else 0.0
        lines.append(",".join(map(repr, [t])) + ",RUNNING,0,1,"
                     + ",".join(repr(float(v)) for v in cmd) + ",1.0,0.0,0.0,0.0,"
                     + f"{pose_t!r}," + ",".join(repr(float(v)) for v in meas)
                     + ",1.0,0.0,0.0,0.0")
    folder.mkdir(exist_ok=True)
    (folder / "telemetry.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    if summary is not None:
        (folder / "summary.json").write_text(json.dumps(summary), encoding="utf-8")
    return folder


@pytest.fixture
def kept_figures(monkeypatch):
    """The figures plot_recording draws, kept open for inspection."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.close("all")
    monkeypatch.setattr(plt, "close", lambda fig=None: None)
    yield plt
    monkeypatch.undo()
    plt.close("all")


def test_figures_are_titled_with_an_error_panel_and_legends_off_the_data(
        tmp_path, kept_figures) -> None:
    rec = _recording(tmp_path / "rec", summary={
        "scene": "stiffen", "started_utc": "2026-12-16T02:39:12+00:00",
        "calibration": ["runs/cal.yaml"]})
    assert main(["plot", str(rec)]) == 0
    figures = [kept_figures.figure(n) for n in kept_figures.get_fignums()]
    assert len(figures) == 3
    for fig in figures:
        title = fig._suptitle.get_text()
        assert title == "stiffen · 2026-12-16 02:39 UTC · calibration cal.yaml"
        fig.canvas.draw()
        for ax in fig.axes:
            legend = ax.get_legend()
            assert legend is not None
            assert legend.get_window_extent().x0 >= ax.get_window_extent().x1
    displacement, rotation, track = figures
    for fig, unit in ((displacement, "mm"), (rotation, "deg")):
        top, bottom = fig.axes
        assert bottom.get_ylabel() == f"error [{unit}]"
        assert "commanded − measured" in bottom.get_title()
        assert np.ptp(top.get_ylim()) >= 1.0 and np.ptp(bottom.get_ylim()) >= 0.02
    (ax,) = track.axes
    assert np.ptp(ax.get_xlim()) >= 1.0 and np.ptp(ax.get_ylim()) >= 1.0


def test_error_panel_is_commanded_minus_measured_at_the_pose_samples(
        tmp_path, kept_figures) -> None:
    rec = _recording(tmp_path / "rec", noise_m=0.0, lag_x_m=0.0005)
    assert main(["plot", str(rec)]) == 0
    displacement = kept_figures.figure(kept_figures.get_fignums()[0])
    x_error = displacement.axes[1].get_lines()[0]
    t, e = x_error.get_xdata(), x_error.get_ydata()
    assert np.allclose(e[t >= 0.3], 0.5) and np.allclose(e[t < 0.3], 0.0)
    assert displacement._suptitle.get_text().startswith("scene not recorded · ")


@pytest.mark.parametrize(("edit", "message"), [
    (lambda text: text[: text.rindex(",", 0, len(text) - 40)],
     "cells where the header has 19 (a truncated or edited file?)"),
    (lambda text: text.replace("RUNNING,0,1", "RUNNING,zero,1", 1),
     "line 2, column 'segment': 'zero' is not a number"),
])
def test_a_truncated_or_malformed_telemetry_is_a_usage_error(tmp_path, edit, message,
                                                             capsys) -> None:
    rec = _recording(tmp_path / "rec")
    path = rec / "telemetry.csv"
    path.write_text(edit(path.read_text()))
    assert main(["plot", str(rec)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and message in err and len(err.strip().splitlines()) == 1


def test_run_json_plot_keeps_stdout_pure_json(tmp_path, capsys) -> None:
    assert main(["run", "stiffen", "--record", str(tmp_path / "rec"), "--plot", "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["scene"] == "stiffen"
    assert f"wrote {tmp_path / 'rec' / 'displacement.png'}" in captured.err


def test_equilibrium_drawing_outlines_the_plates_and_their_openings() -> None:
    """Every plate face is outlined, and a plate with a through-opening has its rim
    drawn (dotted) on both faces, at the opening's radius about the plate's axis."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    from wristctl.figures.equilibrium import draw_equilibrium
    from wristctl.statics import WristModel

    model = WristModel.from_config()
    eq = model.equilibrium(np.full(4, 0.030))
    ax = plt.figure().add_subplot(projection="3d")
    draw_equilibrium(ax, eq)
    plates = model.config.contact.plates
    opened = [p for p in plates if p.opening_diameter_m > 0.0]
    assert opened, "the default wrist.yaml has through-openings"
    rims = [ln for ln in ax.get_lines() if ln.get_linestyle() == ":"]
    assert len(rims) == 2 * len(opened)
    geom = model.geometry
    for plate, pair in zip(opened, (rims[i:i + 2] for i in range(0, len(rims), 2)),
                           strict=True):
        if plate.body in geom.free_bodies:
            i = geom.free_bodies.index(plate.body)
            r, R = eq.positions[i], eq.rotations[i]
        else:
            r, R = np.zeros(3), np.eye(3)
        for line in pair:
            x, y, z = (np.asarray(v) for v in line.get_data_3d())
            local = (np.column_stack((x, y, z)) * 1e-3 - r) @ R  # the plate's frame
            assert np.allclose(np.hypot(local[:, 0], local[:, 1]),
                               0.5 * plate.opening_diameter_m, rtol=1e-9, atol=1e-9)
    plt.close("all")
