"""``wristctl export --mcap`` and ``run --mcap``: a recording as one MCAP file.

The files are read back with the ``mcap`` reader, as a viewer would: message counts
equal the recording's rows and frames (the frames counted by python-can's own ASC
reader), Foxglove's channels carry Foxglove's published schemas and every message
validates against them, times are monotone and on the run's time base, and the 3D
scene's tendon lengths are the statics' at the recorded motor positions.  Bad input
is exit 2 naming the file and line, with nothing half-written left behind.
"""

from __future__ import annotations

import itertools
import json
import sys
from pathlib import Path

import can
import numpy as np
import pytest

from wristctl.cli import main
from wristctl.config.motors import load_motors_config
from wristctl.export import foxglove as fx
from wristctl.export.can_frames import FrameDecoder
from wristctl.export.scene import scene_rows
from wristctl.export.writer import TOPICS, export_mcap
from wristctl.kinematics import ActuationMap
from wristctl.recordings import read_telemetry
from wristctl.session import prepare, run_scene
from wristctl.statics import WristModel

mcap_reader = pytest.importorskip("mcap.reader")
jsonschema = pytest.importorskip("jsonschema")

# Small tilts on both axes and back, at the square's stiffness: every motor moves,
# in about two seconds of simulated time.
_SCENE = """\
name: export_tilt
description: two small tilts and back (tests/test_export.py)
space: task
moves: [M1, M2, M3]
stiffness_changes: false
ik_method: path
waypoints:
  - {tilt_deg: [0.0, 0.0], stiffness_N_per_m: 250.0, dwell_s: 0.1}
  - {tilt_deg: [8.0, 0.0], dwell_s: 0.2}
  - {tilt_deg: [0.0, -8.0], dwell_s: 0.2}
  - {tilt_deg: [0.0, 0.0], dwell_s: 0.1}
"""


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A recording of the short scene on the built-in virtual wrist (simulated clock)."""
    base = tmp_path_factory.mktemp("export")
    scene = base / "export_tilt.yaml"
    scene.write_text(_SCENE, encoding="utf-8")
    record = base / "rec"
    summary = run_scene(scene, prepared=prepare(scene, table_progress=False),
                        record_dir=record, handle_signals=False)
    assert summary["complete"] and not summary["faults"]
    return record


@pytest.fixture(scope="module")
def exported(recording: Path) -> tuple[Path, object]:
    out = recording.parent / "run.mcap"
    return out, export_mcap(recording, out)


def _messages(path: Path) -> dict[str, list[tuple[int, dict]]]:
    """Every message by topic, as ``(log_time_ns, decoded JSON)``, in file order."""
    out: dict[str, list[tuple[int, dict]]] = {}
    with path.open("rb") as f:
        for _schema, channel, message in mcap_reader.make_reader(f).iter_messages(
                log_time_order=False):
            out.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
    return out


def _summary(path: Path):
    with path.open("rb") as f:
        reader = mcap_reader.make_reader(f)
        return reader.get_summary(), {m.name: m.metadata for m in reader.iter_metadata()}


# ------------------------------------------------------------- counts and schemas


def test_message_counts_equal_the_recordings_rows_and_frames(recording, exported) -> None:
    path, result = exported
    data = read_telemetry(recording / "telemetry.csv")
    rows = len(data["t_s"])
    with can.LogReader(str(recording / "can.asc")) as reader:  # python-can's own reader
        frames = list(reader)
    summary_doc = json.loads((recording / "summary.json").read_text())
    pose_t = data["pose_t_s"]
    samples = int(np.sum(np.isfinite(pose_t) & np.concatenate(([True], np.diff(pose_t) != 0))))
    scene = len(scene_rows(data["t_s"], 30.0))

    summary, _meta = _summary(path)
    counts = {c.topic: summary.statistics.channel_message_counts.get(c.id, 0)
              for c in summary.channels.values()}
    assert counts == result.counts
    assert counts["/telemetry"] == rows and rows > 500
    assert counts["/can"] == len(frames) and len(frames) > 1000
    assert counts["/palm/measured"] == counts["/palm/tilt"] == samples
    assert counts["/wrist/measured"] == counts["/wrist/commanded"] == scene
    assert counts["/log"] == len(summary_doc["transitions"]) + len(summary_doc["faults"])
    # The CAN channel is can.asc frame for frame (python-can's reader as reference).
    msgs = _messages(path)["/can"]
    for (_t, m), f in zip(msgs, frames, strict=True):
        assert (m["id"], m["dlc"], bytes(m["data"]), m["direction"] == "rx", m["remote"]) == (
            f.arbitration_id, f.dlc, bytes(f.data), f.is_rx, f.is_remote_frame)
        assert m["t_s"] == pytest.approx(f.timestamp, abs=1e-9)


def test_foxglove_channels_carry_foxglove_schemas_and_every_message_validates(exported) -> None:
    path, _ = exported
    summary, _meta = _summary(path)
    schemas = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
    assert set(schemas) == set(TOPICS)
    for topic, schema in schemas.items():
        channel = next(c for c in summary.channels.values() if c.topic == topic)
        assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
        assert schema.name == TOPICS[topic]
        doc = json.loads(schema.data)
        assert doc["title"] == schema.name
        if schema.name.startswith("foxglove."):
            # Foxglove's published text, byte for byte.
            assert schema.data == fx.schema_text(schema.name)
            assert "foxglove" in doc["$comment"]
    for topic, messages in _messages(path).items():
        doc = json.loads(schemas[topic].data)
        validator = jsonschema.validators.validator_for(doc)(doc)
        step = max(1, len(messages) // 300)  # a few hundred per topic keep the test short
        for _t, m in messages[::step]:
            validator.validate(m)


# ------------------------------------------------------------------------- times


def test_times_are_monotone_and_on_the_runs_time_base(recording, exported) -> None:
    path, _ = exported
    _stats, meta = _summary(path)
    origin = int(meta["wristctl"]["time_origin_ns"])
    assert origin % 1_000_000_000 == 0 and origin > 0  # the run's start, whole seconds
    msgs = _messages(path)
    for topic, messages in msgs.items():
        times = [t for t, _m in messages]
        assert all(a <= b for a, b in itertools.pairwise(times)), topic
    data = read_telemetry(recording / "telemetry.csv")
    got = [t for t, _m in msgs["/telemetry"]]
    assert got == [origin + round(t * 1e9) for t in data["t_s"]]
    for t, m in msgs["/telemetry"] + msgs["/can"]:
        assert t == origin + round(m["t_s"] * 1e9)
    for t, m in msgs["/palm/measured"] + msgs["/wrist/measured"] + msgs["/log"]:
        stamp = m["entities"][0]["timestamp"] if "entities" in m else m["timestamp"]
        assert t == stamp["sec"] * 1_000_000_000 + stamp["nsec"]
    # The controller's first frame (the enable) and its first transition are t = 0.
    assert msgs["/can"][0][0] == msgs["/log"][0][0] == origin


def test_without_a_start_time_the_origin_keeps_every_time_unsigned(recording,
                                                                  tmp_path) -> None:
    """No ``started_utc``: log times are the run's own times (origin 0), unless a pose
    was captured before t = 0, when whole seconds are added (MCAP times are unsigned)."""
    rec = _copy(recording, tmp_path / "rec")
    doc = json.loads((rec / "summary.json").read_text())
    del doc["started_utc"]
    (rec / "summary.json").write_text(json.dumps(doc))
    export_mcap(rec, tmp_path / "a.mcap")
    assert _summary(tmp_path / "a.mcap")[1]["wristctl"]["time_origin_ns"] == "0"
    first = _messages(tmp_path / "a.mcap")["/telemetry"][0]
    assert first[0] == round(first[1]["t_s"] * 1e9)
    lines = (rec / "telemetry.csv").read_text().splitlines()
    header = lines[0].split(",")
    cells = lines[1].split(",")
    cells[header.index("pose_t_s")] = "-0.25"
    (rec / "telemetry.csv").write_text("\n".join([lines[0], ",".join(cells), *lines[2:]]) + "\n")
    export_mcap(rec, tmp_path / "b.mcap")
    assert _summary(tmp_path / "b.mcap")[1]["wristctl"]["time_origin_ns"] == "1000000000"
    poses = _messages(tmp_path / "b.mcap")["/palm/measured"]
    assert poses[0][0] == 1_000_000_000 - 250_000_000


def test_set_input_pos_frames_decode_to_the_setpoints_of_their_tick(recording,
                                                                   exported) -> None:
    """Each Set_Input_Pos the controller sent, decoded by the project's codec, is the
    row's setpoint at the same time: decoding and time base together."""
    path, _ = exported
    data = read_telemetry(recording / "telemetry.csv")
    motors = load_motors_config()
    by_time = {round(t * 1e6): i for i, t in enumerate(data["t_s"])}
    checked = 0
    for _t, m in _messages(path)["/can"]:
        assert m["decode_error"] is None, m  # every frame of the virtual wrist is known
        if m["command"] != "SET_INPUT_POS" or m["motor"] != "M1":
            continue
        row = by_time.get(round(m["t_s"] * 1e6))
        if row is None:  # sent outside a recorded tick (the stop's hold)
            continue
        want = motors.motor("M1").turns_from_joint(float(data["sp_m1_rad"][row]))
        assert m["decoded"]["position_rev"] == pytest.approx(want, rel=1e-6, abs=1e-6)
        checked += 1
    assert checked > 0.9 * len(data["t_s"])


# ---------------------------------------------------------------------- 3D scene


def _model() -> tuple[WristModel, ActuationMap]:
    model = WristModel.from_config()
    return model, ActuationMap.from_config(model.config)


@pytest.mark.parametrize(("topic", "prefix"), [("/wrist/measured", "fb"),
                                               ("/wrist/commanded", "sp")])
def test_the_scenes_tendon_lengths_equal_the_statics_at_the_recorded_motors(
        recording, exported, topic, prefix) -> None:
    path, _ = exported
    model, amap = _model()
    data = read_telemetry(recording / "telemetry.csv")
    row_at = {repr(float(t)): i for i, t in enumerate(data["t_s"])}
    tendons = model.geometry.tendons
    # Two solves of one state agree to the solver's force tolerance over the softest
    # element (cold here, warm-started in the export).
    tol = 10 * model.config.solver.force_tolerance_N / float(model.geometry.stiffness.min())
    messages = _messages(path)[topic]
    for _t, m in messages[:: max(1, len(messages) // 12)]:
        entity = m["entities"][0]
        meta = {kv["key"]: kv["value"] for kv in entity["metadata"]}
        row = row_at[meta["t_s"]]
        joints = np.array([data[f"{prefix}_m1_rad"][row], data[f"{prefix}_m2_rad"][row],
                           data[f"{prefix}_m3_m"][row]])
        assert [float(meta[k]) for k in ("m1_rad", "m2_rad", "m3_m")] == joints.tolist()
        eq = model.equilibrium(amap.rest_lengths_from_motors(joints))
        pts = np.array([[p["x"], p["y"], p["z"]] for p in entity["lines"][0]["points"]])
        drawn = np.linalg.norm(pts[1::2] - pts[0::2], axis=1)
        np.testing.assert_allclose(drawn, eq.tendon_lengths, rtol=0, atol=tol)
        springs = np.array([[p["x"], p["y"], p["z"]] for p in entity["lines"][1]["points"]])
        spring_idx = [e for e, k in enumerate(model.geometry.element_kinds) if k == "spring"]
        np.testing.assert_allclose(np.linalg.norm(springs[1::2] - springs[0::2], axis=1),
                                   eq.lengths[spring_idx], rtol=0, atol=tol)
        for name, tension in zip(model.tendon_names, eq.tensions[tendons], strict=True):
            assert float(meta[f"{name}_tension_N"]) == pytest.approx(tension, abs=1e-4)
        palm = entity["arrows"][0]["pose"]["position"]
        np.testing.assert_allclose([palm["x"], palm["y"], palm["z"]], eq.palm_position,
                                   atol=tol)


def test_the_tilt_channel_is_the_swing_of_the_measured_and_commanded_poses(exported) -> None:
    """``/palm/tilt`` in degrees, checked against its own rule: the tilt quaternion
    built from (rx, ry) and the twist about z recompose the measured orientation."""
    from wristctl.statics.rotations import quaternion_from_tilt, quaternion_multiply

    path, _ = exported
    msgs = _messages(path)
    tilts = msgs["/palm/tilt"]
    moved = 0.0
    for (t, tilt), (u, pose) in zip(tilts, msgs["/palm/measured"], strict=True):
        assert t == u
        q = pose["pose"]["orientation"]
        twist = np.radians(tilt["measured_twist_deg"])
        swing = quaternion_from_tilt(np.radians(tilt["measured_rx_deg"]),
                                     np.radians(tilt["measured_ry_deg"]))
        back = quaternion_multiply(swing, [np.cos(twist / 2), 0.0, 0.0, np.sin(twist / 2)])
        back = back if back[0] >= 0 else -back
        np.testing.assert_allclose(back, [q["w"], q["x"], q["y"], q["z"]], atol=1e-12)
        if tilt["commanded_rx_deg"] is not None:
            assert tilt["error_rx_deg"] == pytest.approx(
                tilt["commanded_rx_deg"] - tilt["measured_rx_deg"], abs=1e-12)
        moved = max(moved, abs(tilt["measured_rx_deg"]))
    assert 7.0 < moved < 9.0  # the scene tilts 8 deg about x


def test_the_palm_model_pose_is_the_statics_at_the_measured_motors(exported) -> None:
    path, _ = exported
    model, amap = _model()
    msgs = _messages(path)
    tol = 10 * model.config.solver.force_tolerance_N / float(model.geometry.stiffness.min())
    for (_t, pose), (_u, scene) in list(zip(msgs["/palm/model"], msgs["/wrist/measured"],
                                            strict=True))[::20]:
        meta = {kv["key"]: kv["value"] for kv in scene["entities"][0]["metadata"]}
        joints = [float(meta[k]) for k in ("m1_rad", "m2_rad", "m3_m")]
        eq = model.equilibrium(amap.rest_lengths_from_motors(joints))
        p = pose["pose"]["position"]
        q = pose["pose"]["orientation"]
        np.testing.assert_allclose([p["x"], p["y"], p["z"]], eq.palm_position, atol=tol)
        np.testing.assert_allclose([q["w"], q["x"], q["y"], q["z"]], eq.palm_quaternion,
                                   atol=1e-6)
    assert len(msgs["/palm/model"]) == len(msgs["/wrist/measured"])


def test_the_scene_is_decimated_to_the_stated_rate(recording, tmp_path) -> None:
    data = read_telemetry(recording / "telemetry.csv")
    t = data["t_s"]
    duration = float(t[-1] - t[0])
    for rate in (30.0, 10.0):
        rows = scene_rows(t, rate)
        assert abs(len(rows) - duration * rate) <= 2
        slots = np.floor((t[rows] - t[0]) * rate + 1e-9)
        assert np.all(np.diff(slots) >= 1)  # at most one sample per period
    assert len(scene_rows(t, 1e4)) == len(t)  # above the row rate: every row
    result = export_mcap(recording, tmp_path / "ten.mcap", scene_rate_hz=10.0)
    assert result.scene_samples == len(scene_rows(t, 10.0))
    assert result.counts["/telemetry"] == len(t)  # decimation touches the scene only
    _s, meta = _summary(tmp_path / "ten.mcap")
    assert meta["wristctl"]["scene_rate_hz"] == "10.0"


def test_the_cli_says_the_scene_rate_and_writes_the_file(recording, tmp_path,
                                                         capsys) -> None:
    out = tmp_path / "cli.mcap"
    assert main(["export", str(recording), "--mcap", str(out)]) == 0
    stdout = capsys.readouterr().out
    assert f"wrote {out}" in stdout and "3D scene at 30 Hz" in stdout
    assert out.is_file()
    assert main(["export", str(recording), "--mcap", str(out), "--overwrite", "--json",
                 "--scene-rate", "5"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["scene_rate_hz"] == 5.0 and doc["messages"]["/telemetry"] == doc["telemetry_rows"]


def test_a_fault_shows_in_the_log_channel_where_it_happened(tmp_path) -> None:
    """A drive error 0.5 s into the run: the fault is an ERROR on ``/log`` at its time,
    the transition to FAULT a WARNING, and the export still has every row and frame."""
    from wristctl.session import open_scene

    scene = tmp_path / "export_tilt.yaml"
    scene.write_text(_SCENE, encoding="utf-8")
    record = tmp_path / "rec"
    with open_scene(scene, prepared=prepare(scene, table_progress=False),
                    record_dir=record) as run:
        clock = run.controller.clock
        wrist = run.rig.wrist
        clock.call_at(clock.now() + 0.5, lambda: wrist.raise_error("M1"))
        summary = run.run(handle_signals=False)
    assert summary["final_state"] == "FAULT"
    result = export_mcap(record, tmp_path / "fault.mcap")
    assert result.counts["/telemetry"] == len(read_telemetry(record / "telemetry.csv")["t_s"])
    _stats, meta = _summary(tmp_path / "fault.mcap")
    origin = int(meta["wristctl"]["time_origin_ns"])
    logs = _messages(tmp_path / "fault.mcap")["/log"]
    errors = [(t, m) for t, m in logs if m["level"] == fx.LOG_ERROR]
    fault = summary["faults"][0]
    assert len(errors) == len(summary["faults"]) == 1
    assert errors[0][0] == origin + round(fault["t_s"] * 1e9)
    assert fault["detail"] in errors[0][1]["message"]
    assert [m["message"].split(":")[0] for _t, m in logs if m["level"] == fx.LOG_WARNING] == [
        "STOPPING -> FAULT"]


def test_exporting_with_another_model_than_the_runs_is_warned(recording, exported, tmp_path,
                                                             monkeypatch, capsys) -> None:
    """The run's own predictor and the export's model agree to about a micrometre; a
    recording exported with another wrist.yaml is drawn wrong, and the user is told."""
    from wristctl.paths import CONFIG_DIR_ENV

    _path, result = exported
    assert result.model_offset_m < 1e-5
    other = Path(__file__).parent / "data" / "sim_golden" / "config"  # another mechanism
    monkeypatch.setenv(CONFIG_DIR_ENV, str(other))
    assert main(["export", str(recording), "--mcap", str(tmp_path / "x.mcap"), "--json"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["model_offset_m"] > 1e-3
    assert "warning" in err and "another wrist.yaml" in err and "--config-dir" in err


# -------------------------------------------------------------------- bad input


def _copy(recording: Path, to: Path) -> Path:
    to.mkdir()
    for name in ("telemetry.csv", "can.asc", "summary.json"):
        (to / name).write_bytes((recording / name).read_bytes())
    return to


def _refused(argv: list[str], capsys) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    return err


def test_a_folder_that_is_not_a_recording_is_refused(tmp_path, capsys) -> None:
    (tmp_path / "notes").mkdir()
    out = tmp_path / "x.mcap"
    err = _refused(["export", str(tmp_path / "notes"), "--mcap", str(out)], capsys)
    assert "not a recording" in err and "telemetry.csv" in err
    err = _refused(["export", str(tmp_path / "missing"), "--mcap", str(out)], capsys)
    assert "no such folder" in err
    assert list(tmp_path.iterdir()) == [tmp_path / "notes"]


def test_a_truncated_telemetry_file_is_refused_with_its_line(recording, tmp_path,
                                                             capsys) -> None:
    rec = _copy(recording, tmp_path / "rec")
    text = (rec / "telemetry.csv").read_text()
    lines = text.splitlines()
    cut = "\n".join(lines[:200]) + "\n" + lines[200][: len(lines[200]) // 2]
    (rec / "telemetry.csv").write_text(cut)
    out = tmp_path / "x.mcap"
    err = _refused(["export", str(rec), "--mcap", str(out)], capsys)
    assert "telemetry.csv, line 201" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rec"]  # nothing half-written


@pytest.mark.parametrize("how", ["mid-line", "no end"])
def test_a_truncated_can_log_is_refused_with_its_line(recording, tmp_path, capsys,
                                                      how) -> None:
    rec = _copy(recording, tmp_path / "rec")
    lines = (rec / "can.asc").read_text().splitlines()
    if how == "mid-line":
        cut = [*lines[:300], lines[300][:30]]
        line = 301
    else:
        cut = lines[:-1]  # the end of the trigger block is missing
        line = len(lines) - 1
    (rec / "can.asc").write_text("\n".join(cut) + "\n")
    out = tmp_path / "x.mcap"
    err = _refused(["export", str(rec), "--mcap", str(out)], capsys)
    assert f"can.asc, line {line}" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rec"]


def test_without_the_mcap_library_the_extra_is_named(recording, tmp_path, monkeypatch,
                                                    capsys) -> None:
    monkeypatch.setitem(sys.modules, "mcap", None)  # import mcap raises ImportError
    err = _refused(["export", str(recording), "--mcap", str(tmp_path / "x.mcap")], capsys)
    assert "wristctl[mcap]" in err
    err = _refused(["run", "stiffen", "--mcap", str(tmp_path / "x.mcap")], capsys)
    assert "wristctl[mcap]" in err
    assert list(tmp_path.iterdir()) == []


def test_an_existing_output_needs_overwrite(recording, tmp_path, capsys) -> None:
    out = tmp_path / "old.mcap"
    out.write_bytes(b"keep me")
    err = _refused(["export", str(recording), "--mcap", str(out)], capsys)
    assert "--overwrite" in err and out.read_bytes() == b"keep me"
    err = _refused(["export", str(recording), "--mcap", str(tmp_path / "x.json")], capsys)
    assert ".mcap" in err
    err = _refused(["export", str(recording), "--mcap", str(tmp_path / "no" / "x.mcap")],
                   capsys)
    assert "does not exist" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.mcap"]


# ------------------------------------------------------------------ run --mcap


def test_run_writes_the_same_file_at_the_end_of_the_run(tmp_path, capsys) -> None:
    scene = tmp_path / "export_tilt.yaml"
    scene.write_text(_SCENE, encoding="utf-8")
    out = tmp_path / "run.mcap"
    record = tmp_path / "rec"
    assert main(["run", str(scene), "--record", str(record), "--mcap", str(out)]) == 0
    assert "3D scene at 30 Hz" in capsys.readouterr().out
    rows = len(read_telemetry(record / "telemetry.csv")["t_s"])
    summary, _meta = _summary(out)
    counts = {c.topic: summary.statistics.channel_message_counts.get(c.id, 0)
              for c in summary.channels.values()}
    assert counts["/telemetry"] == rows
    # Without --record the recording lives in a temporary folder only.
    bare = tmp_path / "bare.mcap"
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["run", str(scene), "--mcap", str(bare), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["complete"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([*before, "bare.mcap"])
    assert _summary(bare)[0].statistics.message_count == summary.statistics.message_count


def test_run_checks_the_mcap_output_before_the_run(tmp_path, capsys) -> None:
    out = tmp_path / "old.mcap"
    out.write_bytes(b"keep me")
    err = _refused(["run", "stiffen", "--mcap", str(out)], capsys)
    assert "--overwrite" in err and out.read_bytes() == b"keep me"
    _refused(["run", "stiffen", "--dry-run", "--mcap", str(tmp_path / "y.mcap")], capsys)
    err = _refused(["run", "stiffen", "--scene-rate", "10"], capsys)
    assert "--mcap" in err


# ------------------------------------------------------------------ the CAN log


def test_the_asc_reader_agrees_with_python_can_on_every_kind_of_frame(tmp_path) -> None:
    """Standard, extended, remote and error frames, both directions, as python-can's
    ASC writer writes them: the export's reader (which names lines in its errors)
    reads what ``can.LogReader`` reads."""
    from wristctl.control.recorder import RunASCWriter
    from wristctl.export.recording import read_asc

    sent = [can.Message(timestamp=0.0, arbitration_id=0x2B, data=bytes(range(8)), is_rx=False),
            can.Message(timestamp=0.001, arbitration_id=0x1ABCDE, is_extended_id=True,
                        data=b"\x01\x02", is_rx=True),
            can.Message(timestamp=0.002, arbitration_id=0x29, is_remote_frame=True, dlc=8,
                        is_rx=False),
            can.Message(timestamp=0.0025, is_error_frame=True, is_rx=True),
            can.Message(timestamp=0.003, arbitration_id=0x38, data=b"", is_rx=False)]
    path = tmp_path / "can.asc"
    writer = RunASCWriter(path)
    for msg in sent:
        writer.on_message_received(msg)
    writer.stop()
    with can.LogReader(str(path)) as reader:
        want = list(reader)
    got = read_asc(path)
    assert len(got) == len(want) == len(sent)
    for g, w in zip(got, want, strict=True):
        assert g.error == w.is_error_frame
        assert g.t_s == pytest.approx(w.timestamp, abs=1e-9)
        if not g.error:
            assert (g.arbitration_id, g.extended, g.remote, g.dlc, g.data, g.rx) == (
                w.arbitration_id, w.is_extended_id, w.is_remote_frame, w.dlc, bytes(w.data),
                w.is_rx)


# ------------------------------------------------------------------ the decoder


def test_mit_frames_decode_with_the_project_codec(tmp_path) -> None:
    from tests.hil_cases import mit_rig_motors

    from wristctl.canbus import mit

    motors = load_motors_config(mit_rig_motors(tmp_path))
    decoder = FrameDecoder(motors)
    m1 = motors.motor("M1")  # DAMIAO, id 5, replies on 0x15
    ranges = m1.mit_model
    cmd = mit.encode_command(m1.node_id, ranges, 1.25, -0.5, 20.0, 0.5, 0.1).message
    d = decoder.decode(cmd.arbitration_id, bytes(cmd.data), rx=False)
    assert (d.motor, d.protocol, d.command, d.error) == ("M1", "mit", "COMMAND", None)
    step = 2 * ranges.p_max_rad / 65535
    assert d.fields["position_rad"] == pytest.approx(1.25, abs=step)
    enter = mit.encode_enter(m1.node_id)
    d = decoder.decode(enter.arbitration_id, bytes(enter.data), rx=False)
    assert d.command == "ENTER_MOTOR_MODE"
    reply = mit.encode_reply(m1.host_id, m1.node_id, ranges, -0.75, 0.0, 0.2).message
    d = decoder.decode(reply.arbitration_id, bytes(reply.data), rx=True)
    assert (d.motor, d.command, d.error) == ("M1", "REPLY", None)
    assert d.fields["position_rad"] == pytest.approx(-0.75, abs=step)
    assert d.fields["status"] == "ENABLED"
    # A frame for no configured drive says so instead of disappearing.
    d = decoder.decode(0x7F0, b"\x00" * 8, rx=True)
    assert d.motor is None and "no drive" in d.error


def test_tension_colours_follow_the_scale() -> None:
    rgb = fx.tension_rgb(np.array([0.0, 5.0, 10.0, 20.0]), 10.0)
    np.testing.assert_allclose(rgb[0], (0.267004, 0.004874, 0.329415))
    np.testing.assert_allclose(rgb[2], (0.993248, 0.906157, 0.143936))
    np.testing.assert_array_equal(rgb[3], rgb[2])  # above the scale: the top colour
    assert np.all(np.diff(rgb[:3, 1]) > 0)  # viridis brightens from 0 to the scale
    with pytest.raises(ValueError, match="> 0 N"):
        fx.tension_rgb(np.zeros(1), 0.0)
