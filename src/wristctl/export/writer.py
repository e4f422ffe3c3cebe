"""``wristctl export --mcap``: one MCAP file of a recording, for Foxglove and PlotJuggler.

The channels and their schemas are listed in ``docs/mcap.md`` (:data:`TOPICS` here).
Every message is JSON; Foxglove's own types carry Foxglove's published JSON schemas
(:mod:`wristctl.export.foxglove`); the telemetry, tilt and CAN channels have JSON
schemas of their own, with the units in the field names.

Times.  Every message's log time is ``origin + t`` where ``t`` is the run's time base
(``telemetry.csv``'s ``t_s``; ``can.asc``'s times, which python-can writes relative
to the first frame, the controller's first enable frame at ``t_s = 0``; the
summary's transition and fault times) and ``origin`` the run's start
(``summary.json``'s ``started_utc``, whole seconds; without it 0, or the whole
seconds that keep every time unsigned), so the tracks line up and Foxglove's
timeline shows the run's date.  The origin is in the file's
``wristctl`` metadata record (``time_origin_ns``).

Nothing half-written is left behind: the whole recording is read and checked first,
the file is written under a temporary name next to the output and renamed over it at
the end; any failure removes the temporary file.

The ``mcap`` library is the optional extra ``wristctl[mcap]``.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from wristctl.config.motors import load_motors_config
from wristctl.control.recorder import TELEMETRY_COLUMNS
from wristctl.errors import InputError, OutputError
from wristctl.export import DEFAULT_SCENE_RATE_HZ
from wristctl.export import foxglove as fx
from wristctl.export.can_frames import Decoded, FrameDecoder
from wristctl.export.recording import Recording, read_recording
from wristctl.export.scene import picture, scene_rows, solve_rows
from wristctl.observations import model_for_recording
from wristctl.statics.rotations import swing_twist

#: Topic → schema name, in the order they are registered.
TOPICS: dict[str, str] = {
    "/wrist/measured": "foxglove.SceneUpdate",
    "/wrist/commanded": "foxglove.SceneUpdate",
    "/palm/measured": "foxglove.PoseInFrame",
    "/palm/commanded": "foxglove.PoseInFrame",
    "/palm/model": "foxglove.PoseInFrame",
    "/palm/tilt": "wristctl.PalmTilt",
    "/tf": "foxglove.FrameTransform",
    "/telemetry": "wristctl.Telemetry",
    "/can": "wristctl.CanFrame",
    "/log": "foxglove.Log",
}

_NS = 1_000_000_000
MODEL_OFFSET_WARN_M = 1e-4
"""A model offset (:class:`ExportResult`) above this [m] means the export's model is
not the run's (the run's own predictor agrees with it to about 1 µm)."""
_ALPHA_COMMANDED = 0.4  # the commanded wrist is drawn see-through over the measured one


def _nullable(kind: str, description: str) -> dict[str, Any]:
    return {"type": [kind, "null"], "description": description}


def telemetry_schema() -> dict[str, Any]:
    """JSON schema of a ``/telemetry`` message: one ``telemetry.csv`` row, its columns
    as fields (units in the names; null for an empty cell)."""
    props: dict[str, Any] = {}
    for name in TELEMETRY_COLUMNS:
        if name == "state":
            props[name] = {"type": "string", "description": "controller state"}
        else:
            props[name] = _nullable("number", f"telemetry.csv column {name} "
                                              "(null: empty cell)")
    return {"title": "wristctl.Telemetry",
            "description": "One control tick of a wristctl recording (telemetry.csv row); "
                           "SI units as the field names say",
            "type": "object", "properties": props, "required": list(TELEMETRY_COLUMNS)}


def tilt_schema() -> dict[str, Any]:
    """JSON schema of a ``/palm/tilt`` message: the palm's tilt and twist [deg] measured
    at a pose sample, with the tilt commanded in that tick (README *Conventions*:
    swing–twist, the tilt as a rotation vector about x and y)."""
    deg = "[deg] (null: not available)"
    props = {"t_s": {"type": "number", "description": "capture time [s]"}}
    for name, what in (("measured_rx_deg", "measured tilt about x"),
                       ("measured_ry_deg", "measured tilt about y"),
                       ("measured_twist_deg", "measured twist about the palm's z"),
                       ("commanded_rx_deg", "commanded tilt about x"),
                       ("commanded_ry_deg", "commanded tilt about y"),
                       ("error_rx_deg", "commanded − measured, about x"),
                       ("error_ry_deg", "commanded − measured, about y")):
        props[name] = _nullable("number", f"{what} {deg}")
    return {"title": "wristctl.PalmTilt",
            "description": "The palm's tilt at a motion-capture sample, measured and "
                           "commanded, in degrees (the paper's Figure 13 rotation panels)",
            "type": "object", "properties": props, "required": list(props)}


def can_schema() -> dict[str, Any]:
    """JSON schema of a ``/can`` message: one frame of ``can.asc``, decoded."""
    byte = {"type": "integer", "minimum": 0, "maximum": 255}
    return {
        "title": "wristctl.CanFrame",
        "description": "One CAN frame of a wristctl recording (can.asc), decoded by "
                       "wristctl's codecs",
        "type": "object",
        "properties": {
            "t_s": {"type": "number", "description": "time on the run's time base [s]"},
            "id": {"type": "integer", "minimum": 0, "description": "arbitration id"},
            "id_hex": {"type": "string"},
            "extended": {"type": "boolean", "description": "29-bit id"},
            "remote": {"type": "boolean", "description": "RTR frame (dlc: requested length)"},
            "error_frame": {"type": "boolean",
                            "description": "an error frame the bus reported (no id, no data)"},
            "dlc": {"type": "integer", "minimum": 0, "maximum": 8},
            "data": {"type": "array", "items": byte, "maxItems": 8},
            "data_hex": {"type": "string"},
            "direction": {"enum": ["rx", "tx"],
                          "description": "rx: received by the controller; tx: sent by it"},
            "motor": _nullable("string", "motor of motors.yaml (null: none)"),
            "protocol": _nullable("string", "odrive or mit"),
            "command": _nullable("string", "what the frame is"),
            "decoded": {"type": "object",
                        "description": "the codec's fields, units in the names"},
            "decode_error": _nullable("string", "why it could not be decoded"),
        },
        "required": ["t_s", "id", "id_hex", "extended", "remote", "error_frame", "dlc", "data",
                     "data_hex",
                     "direction", "motor", "protocol", "command", "decoded", "decode_error"],
    }


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_mcap` wrote.

    Attributes
    ----------
    path : Path
    counts : dict of str to int
        Messages per topic.
    scene_rate_hz : float
        The rate the 3D scene was drawn at [Hz].
    scene_samples : int
        Rows the scene was drawn at (each a statics solve per entity).
    rows : int
        Telemetry rows.
    frames : int
        CAN frames.
    undecoded_frames : int
        Frames no codec decoded (each carries its ``decode_error``).
    unsolved_samples : int
        Scene samples without an equilibrium (not drawn).
    model_offset_m : float
        Largest distance, over the scene samples, between the palm this model puts at
        the commanded motors and the one the run's controller predicted there
        (``cmd_p*``) [m]; NaN without both.  About a micrometre when the export uses
        the run's model; millimetres mean another ``wrist.yaml`` (see
        :data:`MODEL_OFFSET_WARN_M`).
    """

    path: Path
    counts: dict[str, int]
    scene_rate_hz: float
    scene_samples: int
    rows: int
    frames: int
    undecoded_frames: int
    unsolved_samples: int
    model_offset_m: float


def time_origin_ns(summary: dict[str, Any] | None) -> int:
    """The run's start from ``summary.json`` (``started_utc``) [ns since 1970]; 0 without.

    Raises
    ------
    InputError
        ``started_utc`` is not an ISO 8601 time.
    """
    started = (summary or {}).get("started_utc")
    if not started:
        return 0
    try:
        return int(datetime.fromisoformat(str(started)).timestamp()) * _NS
    except ValueError:
        raise InputError(f"summary.json: started_utc {started!r} is not an ISO 8601 time"
                         ) from None


def _origin_before_every_time(origin: int, rec: Recording,
                              entries: list[tuple[float, int, str]]) -> int:
    """``origin``, or, when it is 0 (no ``started_utc``) and a time of the recording is
    negative (a pose captured before the run's t = 0), the whole seconds that make
    every log time ≥ 0 (MCAP times are unsigned)."""
    tel = rec.telemetry
    times = [float(np.nanmin(tel["t_s"]))]
    if np.any(np.isfinite(tel["pose_t_s"])):
        times.append(float(np.nanmin(tel["pose_t_s"])))
    times += [f.t_s for f in rec.frames[:1]] + [e[0] for e in entries[:1]]
    earliest = min(times)
    if origin + earliest * _NS >= 0:
        return origin
    return math.ceil(-earliest) * _NS


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _ns(origin: int, t_s: float) -> int:
    return origin + round(t_s * _NS)


def _finite_or_none(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def _dumps(obj: Any) -> bytes:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()


class _Channels:
    """The MCAP writer with one channel per topic and message counts.

    Messages are collected and written in log-time order at :meth:`finish` (each
    channel's messages then come in time order in the file, whichever pass made them).
    """

    def __init__(self, stream: Any, metadata: dict[str, str]) -> None:
        from mcap.writer import Writer

        self.writer = Writer(stream)
        self.writer.start(profile="", library="wristctl")
        self.writer.add_metadata("wristctl", metadata)
        schema_ids: dict[str, int] = {}
        own = {"wristctl.Telemetry": telemetry_schema(), "wristctl.CanFrame": can_schema(),
               "wristctl.PalmTilt": tilt_schema()}
        self.channel: dict[str, int] = {}
        for topic, name in TOPICS.items():
            if name not in schema_ids:
                data = fx.schema_text(name) if name in fx.SCHEMA_FILES else _dumps(own[name])
                schema_ids[name] = self.writer.register_schema(name, "jsonschema", data)
            self.channel[topic] = self.writer.register_channel(topic, "json", schema_ids[name])
        self.counts = dict.fromkeys(TOPICS, 0)
        self._pending: list[tuple[int, int, int, bytes]] = []

    def add(self, topic: str, t_ns: int, message: dict[str, Any]) -> None:
        self._pending.append((t_ns, len(self._pending), self.channel[topic], _dumps(message)))
        self.counts[topic] += 1

    def finish(self) -> None:
        self._pending.sort(key=lambda m: (m[0], m[1]))
        sequence = dict.fromkeys(self.channel.values(), 0)
        for t_ns, _order, channel, data in self._pending:
            self.writer.add_message(channel, log_time=t_ns, data=data, publish_time=t_ns,
                                    sequence=sequence[channel])
            sequence[channel] += 1
        self._pending.clear()
        self.writer.finish()


def _joints(tel: dict[str, Any], prefix: str, rows: np.ndarray) -> np.ndarray:
    return np.stack([tel[f"{prefix}_m1_rad"][rows], tel[f"{prefix}_m2_rad"][rows],
                     tel[f"{prefix}_m3_m"][rows]], axis=1)


def export_mcap(recording: str | Path | Recording, out: str | Path, *,
                scene_rate_hz: float = DEFAULT_SCENE_RATE_HZ,
                progress: Callable[[str], None] | None = None) -> ExportResult:
    """Write one MCAP file of a recording (see the module docstring for the times).

    Parameters
    ----------
    recording : str, Path or Recording
        A folder written by ``wristctl run --record``, or one already read
        (:func:`~wristctl.export.recording.read_recording`).
    out : str or Path
        The MCAP file; replaced if it exists (the caller checks ``--overwrite``).
    scene_rate_hz : float
        Rate of the 3D scene [Hz] (default 30): each drawn sample is a statics solve of
        the measured and of the commanded motor positions.
    progress : callable, optional
        Called with a short text as the work advances.

    Raises
    ------
    InputError
        The folder is not a recording, or one of its files is truncated or malformed
        (named with the line); nothing is written then.
    ConfigError
        The recording's model (``wrist.yaml``, its calibration overlays) is bad.
    OutputError
        The file could not be written (the temporary file is removed).
    """
    say = progress or (lambda _text: None)
    if not (scene_rate_hz > 0.0 and math.isfinite(scene_rate_hz)):
        raise ValueError(f"the scene rate must be a finite number > 0 Hz, got {scene_rate_hz}")
    rec = recording if isinstance(recording, Recording) else read_recording(recording)
    if rec.summary is None:
        raise InputError(f"{rec.directory}: no summary.json (the 3D scene needs the run's "
                         "model: its calibration and mount)")
    model, actuation = model_for_recording(rec.directory)
    decoder = FrameDecoder(load_motors_config())
    entries = log_entries(rec.summary)
    tel = rec.telemetry
    t = tel["t_s"]
    origin = _origin_before_every_time(time_origin_ns(rec.summary), rec, entries)
    rows = scene_rows(t, scene_rate_hz)

    def solving(what: str) -> Callable[[int], None]:
        return lambda k: say(f"3D scene, {what} motors: {k} / {len(rows)} samples")

    measured = solve_rows(model, actuation, _joints(tel, "fb", rows), solving("measured"))
    commanded = solve_rows(model, actuation, _joints(tel, "sp", rows), solving("commanded"))
    pictures = [[None if eq is None else picture(eq) for eq in eqs]
                for eqs in (measured, commanded)]
    offset = _model_offset(commanded, tel, rows)
    tensions = [p.tensions_N.max() for ps in pictures for p in ps if p is not None]
    scale = float(max(tensions)) if tensions else 1.0
    out_path = Path(out)
    metadata = {
        "recording": str(rec.directory),
        "scene": str(rec.summary.get("scene", "")),
        "started_utc": str(rec.summary.get("started_utc", "")),
        "time_origin_ns": str(origin),
        "calibration": json.dumps(rec.summary.get("calibration") or []),
        "scene_rate_hz": repr(float(scene_rate_hz)),
        "scene_samples": str(len(rows)),
        "tension_scale_max_N": repr(scale),
        "model": model.config.source,
        "model_offset_m": repr(offset),
    }
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{out_path.name}.", suffix=".part",
                                        dir=out_path.parent)
    except OSError as exc:
        raise OutputError(f"could not write {out_path}: {exc.strerror or exc}") from exc
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "wb") as stream:
            ch = _Channels(stream, metadata)
            say("3D scene messages")
            _write_scene(ch, origin, rows, t, tel, pictures, measured, scale)
            say("poses and telemetry")
            _write_poses(ch, origin, tel)
            _write_telemetry(ch, origin, tel)
            say(f"{len(rec.frames)} CAN frames")
            undecoded = _write_can(ch, origin, rec, decoder)
            _write_log(ch, origin, entries)
            say(f"writing {out_path}")
            ch.finish()
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp's 0600 → what open() would give
        os.replace(tmp, out_path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise OutputError(f"could not write {out_path}: {exc.strerror or exc}") from exc
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    unsolved = sum(eq is None for eqs in (measured, commanded) for eq in eqs)
    return ExportResult(out_path, ch.counts, float(scene_rate_hz), len(rows), rec.rows,
                        len(rec.frames), undecoded, unsolved, offset)


def _model_offset(commanded: list[Any], tel: dict[str, Any], rows: np.ndarray) -> float:
    """Largest distance between the model's palm at the commanded motors and the run's
    prediction ``cmd_p*`` at the scene rows [m] (NaN where none can be compared)."""
    cmd = np.stack([tel[f"cmd_p{a}_m"][rows] for a in "xyz"], axis=1)
    d = [float(np.linalg.norm(eq.palm_position - c)) for eq, c in zip(commanded, cmd,
                                                                       strict=True)
         if eq is not None and np.all(np.isfinite(c))]
    return max(d) if d else math.nan


def _write_scene(ch: _Channels, origin: int, rows: np.ndarray, t: np.ndarray,
                 tel: dict[str, Any], pictures: list[list[Any]], measured: list[Any],
                 scale: float) -> None:
    for k, row in enumerate(rows.tolist()):
        t_ns = _ns(origin, float(t[row]))
        for topic, prefix, pics, alpha in (("/wrist/measured", "fb", pictures[0], 1.0),
                                           ("/wrist/commanded", "sp", pictures[1],
                                            _ALPHA_COMMANDED)):
            pic = pics[k]
            if pic is None:
                continue
            meta = {"t_s": repr(float(t[row])), "motors": f"{prefix} (telemetry.csv)",
                    "m1_rad": repr(float(tel[f"{prefix}_m1_rad"][row])),
                    "m2_rad": repr(float(tel[f"{prefix}_m2_rad"][row])),
                    "m3_m": repr(float(tel[f"{prefix}_m3_m"][row])),
                    "tension_scale_max_N": repr(scale)}
            entity = fx.wrist_entity(pic, t_ns, topic.rsplit("/", 1)[1], tension_scale_N=scale,
                                     alpha=alpha, metadata=meta)
            ch.add(topic, t_ns, fx.scene_update([entity]))
            palm = "palm_model" if prefix == "fb" else "palm_commanded_model"
            ch.add("/tf", t_ns, fx.frame_transform(t_ns, "forearm", palm, pic.palm_position_m,
                                                   pic.palm_quaternion_wxyz))
        eq = measured[k]
        if eq is not None:
            ch.add("/palm/model", t_ns, fx.pose_in_frame(t_ns, "forearm", eq.palm_position,
                                                         eq.palm_quaternion))
            ch.add("/tf", t_ns, fx.frame_transform(t_ns, "forearm", "carpal_model",
                                                   eq.position("carpal"),
                                                   eq.quaternion("carpal")))


def _write_poses(ch: _Channels, origin: int, tel: dict[str, Any]) -> None:
    t = tel["t_s"]
    cmd_p = np.stack([tel[f"cmd_p{a}_m"] for a in "xyz"], axis=1)
    cmd_q = np.stack([tel[f"cmd_q{c}"] for c in "wxyz"], axis=1)
    ok = np.flatnonzero(np.all(np.isfinite(cmd_p), axis=1) & np.all(np.isfinite(cmd_q), axis=1))
    for i in ok.tolist():
        t_ns = _ns(origin, float(t[i]))
        ch.add("/palm/commanded", t_ns, fx.pose_in_frame(t_ns, "forearm", cmd_p[i], cmd_q[i]))
    pose_t = tel["pose_t_s"]
    finite = np.isfinite(pose_t)
    new = finite & np.concatenate(([True], pose_t[1:] != pose_t[:-1]))
    p = np.stack([tel[f"palm_p{a}_m"] for a in "xyz"], axis=1)
    q = np.stack([tel[f"palm_q{c}"] for c in "wxyz"], axis=1)
    for i in np.flatnonzero(new).tolist():
        t_ns = _ns(origin, float(pose_t[i]))
        ch.add("/palm/measured", t_ns, fx.pose_in_frame(t_ns, "forearm", p[i], q[i]))
        ch.add("/tf", t_ns, fx.frame_transform(t_ns, "forearm", "palm_measured", p[i], q[i]))
        ch.add("/palm/tilt", t_ns, _tilt_message(float(pose_t[i]), q[i], cmd_q[i]))


def _tilt_deg(q: np.ndarray) -> tuple[float | None, float | None, float | None]:
    if not np.all(np.isfinite(q)):
        return None, None, None
    (rx, ry), twist = swing_twist(q)
    return math.degrees(rx), math.degrees(ry), math.degrees(twist)


def _tilt_message(t_s: float, measured_q: np.ndarray, commanded_q: np.ndarray
                  ) -> dict[str, Any]:
    """A ``/palm/tilt`` message (:func:`tilt_schema`)."""
    mx, my, twist = _tilt_deg(measured_q)
    cx, cy, _ = _tilt_deg(commanded_q)
    return {"t_s": t_s, "measured_rx_deg": mx, "measured_ry_deg": my,
            "measured_twist_deg": twist, "commanded_rx_deg": cx, "commanded_ry_deg": cy,
            "error_rx_deg": None if cx is None or mx is None else cx - mx,
            "error_ry_deg": None if cy is None or my is None else cy - my}


def _write_telemetry(ch: _Channels, origin: int, tel: dict[str, Any]) -> None:
    names = [c for c in TELEMETRY_COLUMNS if c in tel and c != "state"]
    columns = [tel[c].tolist() for c in names]
    states = tel["state"].tolist()
    for i, t in enumerate(tel["t_s"].tolist()):
        row: dict[str, Any] = {c: None for c in TELEMETRY_COLUMNS}
        row["state"] = states[i]
        for name, col in zip(names, columns, strict=True):
            v = col[i]
            row[name] = v if v == v and v not in (math.inf, -math.inf) else None
        ch.add("/telemetry", _ns(origin, t), row)


def _write_can(ch: _Channels, origin: int, rec: Recording, decoder: FrameDecoder) -> int:
    undecoded = 0
    known: dict[tuple[int, bytes, bool, bool, bool, int], Any] = {}  # repeated frames
    for f in rec.frames:
        key = (f.arbitration_id, f.data, f.rx, f.remote, f.extended, f.dlc)
        d = _ERROR_FRAME if f.error else known.get(key)
        if d is None:
            d = known[key] = decoder.decode(f.arbitration_id, f.data, rx=f.rx,
                                            remote=f.remote, extended=f.extended, dlc=f.dlc)
        undecoded += d.error is not None
        t_ns = _ns(origin, f.t_s)
        ch.add("/can", t_ns, {
            "t_s": f.t_s, "id": f.arbitration_id,
            "id_hex": f"0x{f.arbitration_id:08X}" if f.extended else f"0x{f.arbitration_id:03X}",
            "extended": f.extended, "remote": f.remote, "error_frame": f.error, "dlc": f.dlc,
            "data": list(f.data),
            "data_hex": f.data.hex(" ").upper(), "direction": "rx" if f.rx else "tx",
            "motor": d.motor, "protocol": d.protocol, "command": d.command,
            "decoded": _json_safe(d.fields), "decode_error": d.error})
    return undecoded


_ERROR_FRAME = Decoded(None, None, "ERROR_FRAME", {})


def _json_safe(fields: dict[str, Any]) -> dict[str, Any]:
    return {k: (_finite_or_none(v) if isinstance(v, float) else v) for k, v in fields.items()}


def log_entries(summary: dict[str, Any]) -> list[tuple[float, int, str]]:
    """The run's state transitions, faults and interruption as ``(t_s, level, text)``,
    in time order (``foxglove.Log`` levels).

    Raises
    ------
    InputError
        ``summary.json``'s ``transitions`` or ``faults`` are not what a run writes.
    """
    entries: list[tuple[float, int, str]] = []
    try:
        for tr in summary.get("transitions") or []:
            level = fx.LOG_WARNING if tr["new"] == "FAULT" else fx.LOG_INFO
            # t_s since schema_version 1; recordings from before it say t.
            t_s = tr["t_s"] if "t_s" in tr else tr["t"]
            entries.append((float(t_s), level,
                            f"{tr['old']} -> {tr['new']}: {tr.get('reason', '')}"))
        for fault in summary.get("faults") or []:
            entries.append((float(fault["t_s"]), fx.LOG_ERROR,
                            f"FAULT ({fault.get('kind', '?')}): {fault.get('detail', '')}"))
        interrupted = summary.get("interrupted")
        if interrupted:
            entries.append((float(summary.get("duration_s") or 0.0), fx.LOG_WARNING,
                            f"interrupted by {interrupted.get('signal', '?')}: "
                            f"{interrupted.get('reason', '')}"))
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise InputError(f"summary.json: a transition or fault lacks or misstates "
                         f"{exc} (expected {{t_s, old, new, reason}} and {{t_s, kind, detail}})"
                         ) from None
    return sorted(entries, key=lambda e: e[0])


def _write_log(ch: _Channels, origin: int, entries: list[tuple[float, int, str]]) -> None:
    for t_s, level, text in entries:
        t_ns = _ns(origin, t_s)
        ch.add("/log", t_ns, fx.log(t_ns, level, text))
