"""Motion capture of the real rig through libmotioncapture (PyPI ``motioncapture``).

libmotioncapture gives one API over OptiTrack (NatNet), Vicon, Qualisys, VRPN and a
mock backend: ``motioncapture.connect(system, {key: value})``, then
``waitForNextFrame()`` and ``rigidBodies`` (name → position, rotation).  The
``mocap:`` section of ``config/mocap.yaml`` names the two tracked rigid bodies, the
forearm's and the palm's, and each body's fixed offset from the tracked body to the
frame of README *Conventions* (the forearm frame; the palm frame at the centre of the
palm's tendon-node plane).  :class:`MocapPoseSource` turns every frame into the palm
pose in the forearm frame, as the paper's markers give it, and is a
:class:`~wristctl.pose.PoseSource`.

Conventions of this module:

* an offset ``(o, q_o)`` of a frame F from a tracked body B is F's origin in B's
  coordinates [m] and F's orientation in B (unit quaternion w-x-y-z): a point at
  ``x`` in F is at ``p_B + R_B (o + R_o x)`` in the capture system's world;
* libmotioncapture's quaternion (an Eigen ``Quaternionf``, single precision) is read
  by its ``w``, ``x``, ``y``, ``z`` attributes, never by element order (Eigen stores
  x, y, z, w), in :func:`quaternion_wxyz_from_mocap`;
* **time stamps are the host's receive time** (``time.perf_counter``, the clock of
  the controller and of the UDP pose stream): the Python API gives no capture time,
  so the system's own latency (a few ms for the paper's 60 frames/s system) is
  inside every sample's age.

A frame in which either body is missing (lost), in which the palm is outside the
physical bounds of ``mocap.bounds`` (or a quaternion is not unit), and a stream that
stops delivering frames for longer than ``frozen_after_s`` are reported (counted in
:meth:`MocapPoseSource.stats`, the last reason in ``last_problem``) and never used as
a measurement: such a frame yields no sample.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristctl.config._schema import (
    Where,
    as_float,
    as_mapping,
    as_str,
    as_vector,
    load_yaml,
)
from wristctl.errors import CommunicationError, UsageError
from wristctl.pose import PoseSample, ReceivedPoses, unit_quaternion
from wristctl.statics.rotations import (
    USER_QUATERNION_NORM_TOLERANCE,
    matrix_from_quaternion,
    quaternion_multiply,
    swing_twist,
)

FloatArray = NDArray[np.float64]

SYSTEMS = ("optitrack", "optitrack_closed_source", "vicon", "qualisys", "vrpn", "nokov",
           "motionanalysis", "fzmotion", "mock")
"""Backends of libmotioncapture (which ones a wheel carries depends on its build)."""


# ------------------------------------------------------------------ maths
def compose(p_a: ArrayLike, q_a: ArrayLike, p_b: ArrayLike, q_b: ArrayLike
            ) -> tuple[FloatArray, FloatArray]:
    """``T_a ∘ T_b``: the pose of frame B given in A, expressed where A is given.

    Parameters
    ----------
    p_a, q_a : array_like, shape (3,) and (4,)
        Pose of A [m] and unit quaternion w-x-y-z.
    p_b, q_b : array_like, shape (3,) and (4,)
        Pose of B in A.

    Returns
    -------
    p, q : ndarray, shape (3,) and (4,)
        ``p_a + R_a p_b`` [m] and ``q_a ⊗ q_b``.
    """
    p_a, p_b = _vec3(p_a, "p_a"), _vec3(p_b, "p_b")
    q_a, q_b = _quat(q_a, "q_a"), _quat(q_b, "q_b")
    return p_a + matrix_from_quaternion(q_a) @ p_b, quaternion_multiply(q_a, q_b)


def relative(p_a: ArrayLike, q_a: ArrayLike, p_b: ArrayLike, q_b: ArrayLike
             ) -> tuple[FloatArray, FloatArray]:
    """``T_a⁻¹ ∘ T_b``: the pose of B in A's frame, both given in a common world.

    Returns
    -------
    p, q : ndarray, shape (3,) and (4,)
        ``R_aᵀ (p_b − p_a)`` [m] and ``q_a* ⊗ q_b``.
    """
    p_a, p_b = _vec3(p_a, "p_a"), _vec3(p_b, "p_b")
    q_a, q_b = _quat(q_a, "q_a"), _quat(q_b, "q_b")
    conj = q_a * np.array([1.0, -1.0, -1.0, -1.0])
    return matrix_from_quaternion(q_a).T @ (p_b - p_a), quaternion_multiply(conj, q_b)


def palm_in_forearm(forearm_body: tuple[ArrayLike, ArrayLike],
                    palm_body: tuple[ArrayLike, ArrayLike],
                    forearm_offset: tuple[ArrayLike, ArrayLike],
                    palm_offset: tuple[ArrayLike, ArrayLike]
                    ) -> tuple[FloatArray, FloatArray]:
    """The palm frame's pose in the forearm frame from the two tracked bodies.

    Parameters
    ----------
    forearm_body, palm_body : (position [m], quaternion w-x-y-z)
        The tracked bodies' poses in the capture system's world.
    forearm_offset, palm_offset : (position [m], quaternion w-x-y-z)
        Each README frame in its tracked body (module docstring).

    Returns
    -------
    position_m, quaternion_wxyz : ndarray, shape (3,) and (4,)
        Palm frame origin in the forearm frame and its orientation (unit, ``w ≥ 0``).
    """
    fa = compose(*forearm_body, *forearm_offset)
    pa = compose(*palm_body, *palm_offset)
    p, q = relative(*fa, *pa)
    return p, np.asarray(unit_quaternion(q))


def quaternion_wxyz_from_mocap(rotation: Any) -> tuple[float, float, float, float]:
    """libmotioncapture's rotation (attributes ``w, x, y, z``) as a w-x-y-z tuple,
    unnormalised."""
    return (float(rotation.w), float(rotation.x), float(rotation.y), float(rotation.z))


def _vec3(v: ArrayLike, name: str) -> FloatArray:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {a.shape}")
    return a


def _quat(q: ArrayLike, name: str) -> FloatArray:
    a = np.asarray(q, dtype=float)
    if a.shape != (4,):
        raise ValueError(f"{name} must have shape (4,) (w, x, y, z), got {a.shape}")
    n = float(np.linalg.norm(a))
    if not abs(n - 1.0) <= USER_QUATERNION_NORM_TOLERANCE:
        raise ValueError(f"{name} must be a unit quaternion, got norm {n:.6g}")
    return a / n


# ------------------------------------------------------------------ configuration
@dataclass(frozen=True)
class BodySpec:
    """One tracked rigid body and the README frame's offset from it."""

    name: str
    offset_position_m: tuple[float, float, float]
    offset_quaternion_wxyz: tuple[float, float, float, float]

    @property
    def offset(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        return self.offset_position_m, self.offset_quaternion_wxyz


@dataclass(frozen=True)
class MocapConfig:
    """The ``mocap:`` section (``config/mocap.yaml``).

    Attributes
    ----------
    forearm, palm : BodySpec
    min_rate_hz : float
        Below this frame rate ``wristctl pose`` says the controller will lack poses.
    frozen_after_s : float
        No frame for this long is a frozen stream [s].
    max_offset_m : float
        The palm frame origin farther than this from the forearm's is out of bounds.
    max_tilt_deg : float
        A palm tilt (swing angle) above this is out of bounds [deg].
    source : str
        The file read.
    """

    forearm: BodySpec
    palm: BodySpec
    min_rate_hz: float
    frozen_after_s: float
    max_offset_m: float
    max_tilt_deg: float
    source: str = ""


def _body(value: Any, where: Where) -> BodySpec:
    m = as_mapping(value, where, ("body", "offset_position_m", "offset_quaternion_wxyz"))
    q = as_vector(m["offset_quaternion_wxyz"], where.key("offset_quaternion_wxyz"), 4)
    n = math.sqrt(sum(x * x for x in q))
    if not abs(n - 1.0) <= USER_QUATERNION_NORM_TOLERANCE:
        raise where.key("offset_quaternion_wxyz").error(
            f"must be a unit quaternion (w, x, y, z), got norm {n:.6g} (allowed |norm - 1| <= "
            f"{USER_QUATERNION_NORM_TOLERANCE:g})")
    p = as_vector(m["offset_position_m"], where.key("offset_position_m"), 3)
    return BodySpec(as_str(m["body"], where.key("body")), (p[0], p[1], p[2]),
                    unit_quaternion(q))


def mocap_config_from_data(data: Any, where: Where) -> MocapConfig:
    """Validate a parsed ``mocap.yaml`` document."""
    root = as_mapping(data, where, ("mocap",))
    w = where.key("mocap")
    m = as_mapping(root["mocap"], w, ("forearm", "palm", "min_rate_hz", "frozen_after_s",
                                       "bounds"))
    b = as_mapping(m["bounds"], w.key("bounds"), ("max_offset_m", "max_tilt_deg"))
    forearm, palm = _body(m["forearm"], w.key("forearm")), _body(m["palm"], w.key("palm"))
    if forearm.name == palm.name:
        raise w.key("palm").key("body").error(
            f"the palm's body must differ from the forearm's, both are {palm.name!r}")
    return MocapConfig(
        forearm, palm,
        min_rate_hz=as_float(m["min_rate_hz"], w.key("min_rate_hz"), positive=True),
        frozen_after_s=as_float(m["frozen_after_s"], w.key("frozen_after_s"), positive=True),
        max_offset_m=as_float(b["max_offset_m"], w.key("bounds").key("max_offset_m"),
                              positive=True),
        max_tilt_deg=as_float(b["max_tilt_deg"], w.key("bounds").key("max_tilt_deg"),
                              positive=True, high=180.0),
        source=where.source)


def load_mocap_config(path: str | Path | None = None) -> MocapConfig:
    """Read ``mocap.yaml`` (the built-in one when None).

    Raises
    ------
    ConfigError
        Naming the file, the key and the rule broken.
    """
    from wristctl.paths import default_config_file

    data, where = load_yaml(path if path is not None else default_config_file("mocap.yaml"))
    return mocap_config_from_data(data, where)


# ------------------------------------------------------------------ checks
def check_bounds(position_m: ArrayLike, quaternion_wxyz: ArrayLike, config: MocapConfig
                 ) -> str | None:
    """Why the palm pose is physically impossible for the wrist, or None."""
    p = np.asarray(position_m, dtype=float)
    if not np.all(np.isfinite(p)):
        return f"palm position not finite: {p.tolist()}"
    d = float(np.linalg.norm(p))
    if d > config.max_offset_m:
        return (f"palm origin {d * 1e3:.1f} mm from the forearm's (bounds.max_offset_m = "
                f"{config.max_offset_m * 1e3:.1f} mm)")
    tilt_vector, _twist = swing_twist(np.asarray(quaternion_wxyz, dtype=float))
    tilt = math.degrees(float(np.hypot(*tilt_vector)))
    if tilt > config.max_tilt_deg:
        return f"palm tilt {tilt:.1f} deg (bounds.max_tilt_deg = {config.max_tilt_deg:g} deg)"
    return None


def parse_mocap_options(system: str, options: list[str]) -> tuple[str, dict[str, str]]:
    """``--mocap SYSTEM[:HOST]`` and ``--mocap-option KEY=VALUE`` → (system, cfg).

    Raises
    ------
    UsageError
        An empty system, an option without ``=``, or a host given twice.
    """
    name, sep, host = system.partition(":")
    if not name:
        raise UsageError(f"--mocap expects SYSTEM[:HOST] with SYSTEM one of {list(SYSTEMS)}, "
                         f"got {system!r}")
    cfg: dict[str, str] = {}
    for text in options:
        key, eq, value = text.partition("=")
        if not eq or not key:
            raise UsageError(f"--mocap-option expects KEY=VALUE (e.g. hostname=10.0.0.2 or "
                             f"rigid_bodies=...), got {text!r}")
        cfg[key] = value
    if sep:
        if not host:
            raise UsageError(f"--mocap {system}: the host after ':' is empty")
        if "hostname" in cfg and cfg["hostname"] != host:
            raise UsageError(f"--mocap {system} and --mocap-option hostname={cfg['hostname']} "
                             "name two hosts: give one")
        cfg["hostname"] = host
    return name, cfg


def palm_from_frame(bodies: Mapping[str, Any], config: MocapConfig
                    ) -> tuple[tuple[FloatArray, FloatArray] | None, str, str]:
    """The palm pose of one libmotioncapture frame, or why there is none.

    Parameters
    ----------
    bodies : mapping of str to rigid body
        ``rigidBodies`` of the frame (objects with ``position`` and ``rotation``).
    config : MocapConfig

    Returns
    -------
    pose : (position [m], quaternion w-x-y-z) or None
        The palm frame in the forearm frame.
    kind : str
        ``""``, ``"lost_body"`` or ``"out_of_bounds"`` (also a non-unit quaternion or
        a non-finite position).
    why : str
        What was wrong, naming the body and the rule.
    """
    poses = []
    for spec in (config.forearm, config.palm):
        body = bodies.get(spec.name)
        if body is None:
            return None, "lost_body", (f"rigid body {spec.name!r} not in the frame (bodies "
                                       f"seen: {sorted(bodies)})")
        q = quaternion_wxyz_from_mocap(body.rotation)
        n = math.sqrt(sum(x * x for x in q))
        p = np.asarray(body.position, dtype=float)
        if not (math.isfinite(n) and abs(n - 1.0) <= USER_QUATERNION_NORM_TOLERANCE
                and p.shape == (3,) and np.all(np.isfinite(p))):
            return None, "out_of_bounds", (f"rigid body {spec.name!r}: position {p.tolist()} "
                                           f"or quaternion {q} (norm {n:.6g}) is not a pose")
        poses.append((p, np.asarray(q) / n))
    p, q = palm_in_forearm(poses[0], poses[1], config.forearm.offset, config.palm.offset)
    why = check_bounds(p, q, config)
    if why is not None:
        return None, "out_of_bounds", why
    return (p, q), "", ""


# ------------------------------------------------------------------ the source
def connect_mocap(system: str, options: Mapping[str, str]) -> Any:
    """``motioncapture.connect(system, options)``, its failures as wristctl errors.

    Raises
    ------
    UsageError
        libmotioncapture is not installed, or does not know ``system``.
    CommunicationError
        The backend could not connect (its own message included).
    """
    try:
        import motioncapture
    except ImportError as exc:
        raise UsageError("--mocap needs libmotioncapture: pip install 'wristctl[mocap]' "
                         "(PyPI motioncapture)") from exc
    try:
        return motioncapture.connect(system, dict(options))
    except RuntimeError as exc:
        if "Unknown motion capture type" in str(exc):
            raise UsageError(f"--mocap {system}: libmotioncapture does not know this "
                             f"system; its backends are {list(SYSTEMS)} (as built into "
                             "the installed wheel)") from exc
        raise CommunicationError(f"motion capture {system}: cannot connect ({exc})") from exc


class MocapPoseSource(ReceivedPoses):
    """A :class:`~wristctl.pose.PoseSource` fed by a libmotioncapture client.

    A daemon thread waits for frames (``waitForNextFrame``, blocking in the library
    with the GIL released) and keeps the newest ``maxlen`` palm samples.  Stop it with
    :meth:`close` (or a ``with`` block); a backend that never delivers another frame
    cannot be interrupted, so the thread is a daemon and ``close`` waits at most
    ``join_s``.  :meth:`connect` connects and wraps in one step.

    Parameters
    ----------
    client : object
        A connected ``motioncapture.MotionCapture`` (anything with
        ``waitForNextFrame()`` and ``rigidBodies``).
    system : str
        Its name, for the messages and the summary.
    config : MocapConfig
    clock_now : callable
        The receive-time clock (``time.perf_counter``, README Conventions time base).
    maxlen : int
        Samples kept.
    """

    def __init__(self, client: Any, system: str, config: MocapConfig, *,
                 clock_now: Callable[[], float] = time.perf_counter, maxlen: int = 10_000,
                 join_s: float = 1.0) -> None:
        super().__init__(maxlen, clock_now)
        self.system = system
        self.config = config
        self._join_s = join_s
        self._mc = client
        self.frames = 0
        self.received = 0
        self.lost_body = 0
        self.out_of_bounds = 0
        self.frozen = 0
        self.last_problem = ""
        self.bodies_seen: tuple[str, ...] = ()
        self.error: BaseException | None = None
        self._last_frame_t: float | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="MocapPoseSource", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                self._mc.waitForNextFrame()
                t = self._clock_now()  # the receive time: the API gives no capture time
                self._frame(t, self._mc.rigidBodies)
        except BaseException as exc:  # re-raised by close() in the owner's thread
            if not self._stop.is_set():
                self.error = exc

    def _problem(self, text: str) -> None:
        self.last_problem = text

    def _frame(self, t: float, bodies: Mapping[str, Any]) -> None:
        """One frame received at ``t`` [s]: a sample, or a counted reason why not."""
        with self._lock:
            self.frames += 1
            if self._last_frame_t is not None and \
                    t - self._last_frame_t > self.config.frozen_after_s:
                self.frozen += 1
                self._problem(f"no frame for {t - self._last_frame_t:.3f} s "
                              f"(frozen_after_s = {self.config.frozen_after_s:g} s)")
            self._last_frame_t = t
            self.bodies_seen = tuple(sorted(bodies))
            pose, kind, why = palm_from_frame(bodies, self.config)
            if pose is None:
                if kind == "lost_body":
                    self.lost_body += 1
                else:
                    self.out_of_bounds += 1
                self._problem(why)
                return
            if self._samples and not t > self._samples[-1].t:
                return  # two frames within the clock's resolution: keep the first
            p, q = pose
            self._samples.append(PoseSample(t, (float(p[0]), float(p[1]), float(p[2])),
                                            unit_quaternion(q)))
            self.received += 1

    @classmethod
    def connect(cls, system: str, options: Mapping[str, str], config: MocapConfig,
                **kwargs: Any) -> MocapPoseSource:
        """Connect to ``system`` (:func:`connect_mocap`) and read it."""
        return cls(connect_mocap(system, options), system, config, **kwargs)

    def stats(self) -> dict[str, Any]:
        """Counts for a run's summary (``pose_stream``)."""
        with self._lock:
            return {"system": self.system, "frames": self.frames, "received": self.received,
                    "lost_body": self.lost_body, "out_of_bounds": self.out_of_bounds,
                    "frozen": self.frozen, "last_problem": self.last_problem or None,
                    "time_stamps": "host receive time"}

    def close(self) -> None:
        """Stop the thread (waits at most ``join_s``: a stalled backend cannot be
        interrupted, its daemon thread ends with the process).

        Raises
        ------
        BaseException
            What stopped the receiving thread, if something did.
        """
        if not self._stop.is_set():
            self._stop.set()
            self._thread.join(timeout=self._join_s)
        if self.error is not None:
            err, self.error = self.error, None
            raise CommunicationError(f"motion capture {self.system}: "
                                     f"{type(err).__name__}: {err}") from err

    def __enter__(self) -> MocapPoseSource:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
