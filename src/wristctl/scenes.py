"""Motion scripts ("scenes"): YAML files that say what to do and what they need.

A scene is data (``config/scenes/*.yaml`` or any user path), validated once at load
into a frozen :class:`Scene`.  It declares what it needs so that the controller and
the simulator compute nothing else (``docs/running.md``, *Scene files*):

* ``space`` — ``task`` (waypoints are palm tilts and stiffness: inverse kinematics
  every tick) or ``motor`` (waypoints are M1/M2 angles and M3 travel: no IK at all);
* ``moves`` — which axes move (``M1``, ``M2``, ``M3``); the others are never
  replanned; waypoints that move an undeclared axis are an error;
* ``mount`` gravity, and an optional ``load`` hung on the palm (simulation);
* ``waypoints`` with dwell times, or a ``pattern`` (the paper's conical motion);
* a task waypoint gives its tilt either as ``tilt_deg`` or, for the paper's "limit
  angle" (section 5.2 b-c), as ``limit_azimuth_deg``: the tilt direction, with the
  tilt a stated fraction of the model's limit there (the scene's
  ``tilt_fraction_of_limit``).  Such a scene is resolved against the model that
  runs it (:func:`resolve_limits`), so its amplitudes follow the mechanism.

Units at this edge are labelled: degrees, millimetres, N/m, seconds.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from wristctl.config._schema import (
    Where,
    as_float,
    as_list,
    as_mapping,
    as_str,
    as_vector,
    load_yaml,
)
from wristctl.disk_cache import cached_json, quantized, solver_source_digest
from wristctl.paths import scene_dirs, user_file

if TYPE_CHECKING:
    from wristctl.statics import WristModel

SPACES = ("task", "motor")
MOTOR_AXES = ("M1", "M2", "M3")
IK_METHODS = ("path", "exact", "table", "linear")


@dataclass(frozen=True)
class TaskWaypoint:
    """A palm target: tilt rotation vector ``(rx, ry)`` [rad] and radial stiffness [N/m].

    A waypoint written with ``limit_azimuth_deg`` carries its direction in
    ``limit_azimuth_rad`` (0 tilts about +x, π/2 about +y) and NaN tilts until
    :func:`resolve_limits` sets them from the model; ``limit_tilt_rad`` is then the
    model's limit along that direction at the waypoint's stiffness.
    """

    tilt_rad: tuple[float, float]
    stiffness_N_per_m: float
    dwell_s: float
    limit_azimuth_rad: float | None = None
    limit_tilt_rad: float | None = None

    @property
    def resolved(self) -> bool:
        """False for a limit waypoint whose tilt is not yet set from a model."""
        return not (math.isnan(self.tilt_rad[0]) or math.isnan(self.tilt_rad[1]))


@dataclass(frozen=True)
class MotorWaypoint:
    """Joint-side motor target ``(θ1 [rad], θ2 [rad], d3 [m])``."""

    motors: tuple[float, float, float]
    dwell_s: float


@dataclass(frozen=True)
class ConePattern:
    """The conical motion of the paper's eq. (9): ``q_i = q_n + A sin(f t + 2π i / 4)``.

    In motor space this is ``θ1 = (A/r) cos(f t)``, ``θ2 = −(A/r) sin(f t)`` (README
    Conventions): constant deflection, one revolution per ``period_s``.
    """

    amplitude_m: float
    period_s: float
    cycles: float
    m3_m: float


@dataclass(frozen=True)
class Load:
    """A mass hung on the palm (simulation only): mass [kg] at a palm-frame point [m]."""

    mass_kg: float
    point_m: tuple[float, float, float]


@dataclass(frozen=True)
class Scene:
    """A validated motion script (see module docstring)."""

    name: str
    description: str
    source: str
    space: str
    moves: tuple[str, ...]
    stiffness_changes: bool
    gravity_m_s2: tuple[float, float, float]
    load: Load | None
    ik_method: str
    waypoints: tuple[TaskWaypoint, ...] | tuple[MotorWaypoint, ...]
    pattern: ConePattern | None
    tilt_fraction_of_limit: float | None = None

    @property
    def moving_mask(self) -> tuple[bool, bool, bool]:
        """Per motor (M1, M2, M3): does the scene move it?"""
        return tuple(m in self.moves for m in MOTOR_AXES)  # type: ignore[return-value]

    @property
    def needs_limits(self) -> bool:
        """True while a limit waypoint waits for :func:`resolve_limits`."""
        return any(isinstance(w, TaskWaypoint) and not w.resolved for w in self.waypoints)


def builtin_scene_names() -> tuple[str, ...]:
    """Names of the scenes that can be named: shipped in ``config/scenes``, and in the
    user's configuration folder's ``scenes/`` (``docs/configuration.md``, *Configuration reach*)."""
    return tuple(sorted({p.stem for d in scene_dirs() for p in d.glob("*.yaml")}))


def load_scene(name_or_path: str | Path) -> Scene:
    """Load a built-in scene by name, or a scene file from any path.

    Raises
    ------
    ConfigError
        Unknown scene, unreadable file, or an invalid key (named, with what is allowed).
    """
    p = Path(name_or_path)
    if p.suffix not in (".yaml", ".yml") and not p.exists():
        found = [f for d in scene_dirs()
                 if (f := user_file(d, f"{name_or_path}.yaml")) is not None]
        if not found:
            raise Where(str(name_or_path)).error(
                f"no such scene; built-in scenes are {list(builtin_scene_names())}, or give "
                "the path of a scene file"
            )
        p = found[0]
    data, where = load_yaml(p)
    return parse_scene(data, where)


def parse_scene(data: Any, where: Where) -> Scene:
    """Validate a parsed scene document (see :func:`load_scene`)."""
    top = as_mapping(
        data, where,
        required=("name", "space", "moves"),
        optional=("description", "stiffness_changes", "mount", "load", "ik_method",
                  "waypoints", "pattern", "tilt_fraction_of_limit"),
    )
    name = as_str(top["name"], where.key("name"))
    space = as_str(top["space"], where.key("space"), choices=SPACES)
    moves_w = where.key("moves")
    moves = tuple(as_str(m, moves_w.key(i), choices=MOTOR_AXES)
                  for i, m in enumerate(as_list(top["moves"], moves_w, min_items=1)))
    if len(set(moves)) != len(moves):
        raise moves_w.error(f"an axis is listed twice: {list(moves)}")
    stiffness_changes = top.get("stiffness_changes", False)
    if not isinstance(stiffness_changes, bool):
        raise where.key("stiffness_changes").error("expected true or false")
    gravity = (0.0, 0.0, -9.81)
    if "mount" in top:
        mw = where.key("mount")
        mount = as_mapping(top["mount"], mw, required=("gravity_m_s2",))
        gravity = as_vector(mount["gravity_m_s2"], mw.key("gravity_m_s2"), 3)  # type: ignore[assignment]
        g = math.sqrt(sum(x * x for x in gravity))
        if g > MAX_GRAVITY_M_S2:
            raise mw.key("gravity_m_s2").error(
                f"|g| = {g:.4g} m/s^2 is more than {MAX_GRAVITY_M_S2 / 9.81:g} g; a mount "
                f"gives the direction of Earth's gravity (|g| about 9.81 m/s^2)")
    load = None
    if top.get("load") is not None:
        lw = where.key("load")
        spec = as_mapping(top["load"], lw, required=("mass_kg",), optional=("point_m",))
        load = Load(as_float(spec["mass_kg"], lw.key("mass_kg"), positive=True, high=5.0,
                             plausible=(0.0, 1.0)),
                    as_vector(spec.get("point_m", [0.0, 0.0, 0.0]), lw.key("point_m"), 3))  # type: ignore[arg-type]
    ik_method = as_str(top.get("ik_method", "path"), where.key("ik_method"), choices=IK_METHODS)
    has_wp, has_pattern = "waypoints" in top, "pattern" in top
    if has_wp == has_pattern:
        raise where.error("give exactly one of 'waypoints' or 'pattern'")
    pattern = None
    waypoints: tuple = ()
    if has_pattern:
        if space != "motor":
            raise where.key("pattern").error("a pattern runs in motor space: set space: motor")
        pattern = _parse_cone(top["pattern"], where.key("pattern"))
    elif space == "task":
        waypoints = _parse_task_waypoints(top["waypoints"], where.key("waypoints"))
    else:
        waypoints = _parse_motor_waypoints(top["waypoints"], where.key("waypoints"))
    fraction = _parse_fraction(top, waypoints, where)
    scene = Scene(
        name=name,
        description=str(top.get("description", "")),
        source=where.source,
        space=space,
        moves=moves,
        stiffness_changes=stiffness_changes,
        gravity_m_s2=gravity,  # type: ignore[arg-type]
        load=load,
        ik_method=ik_method,
        waypoints=waypoints,
        pattern=pattern,
        tilt_fraction_of_limit=fraction,
    )
    _check_declarations(scene, where)
    return scene


def _parse_fraction(top: Mapping[str, Any], waypoints: tuple, where: Where) -> float | None:
    """``tilt_fraction_of_limit``: required by, and only allowed with, limit waypoints."""
    uses = any(isinstance(w, TaskWaypoint) and w.limit_azimuth_rad is not None
               for w in waypoints)
    fw = where.key("tilt_fraction_of_limit")
    if "tilt_fraction_of_limit" not in top:
        if uses:
            raise fw.error("a waypoint gives limit_azimuth_deg: say how far towards the "
                           "limit it goes, a number in (0, 1] (e.g. 0.8)")
        return None
    if not uses:
        raise fw.error("no waypoint gives limit_azimuth_deg; remove the key or give "
                       "limit_azimuth_deg instead of tilt_deg")
    f = as_float(top["tilt_fraction_of_limit"], fw, positive=True)
    if f > 1.0:
        raise fw.error(f"a fraction of the limit must be in (0, 1], got {f}")
    return f


def _parse_task_waypoints(value: Any, where: Where) -> tuple[TaskWaypoint, ...]:
    items = as_list(value, where, min_items=1)
    out = []
    stiffness = None
    for i, item in enumerate(items):
        w = where.key(i)
        spec = as_mapping(item, w, optional=("tilt_deg", "limit_azimuth_deg",
                                             "stiffness_N_per_m", "dwell_s"))
        azimuth = None
        if ("tilt_deg" in spec) == ("limit_azimuth_deg" in spec):
            raise w.error("give exactly one of 'tilt_deg' [rx, ry] (deg) or "
                          "'limit_azimuth_deg' (the direction of a limit tilt, deg)")
        if "tilt_deg" in spec:
            rx, ry = as_vector(spec["tilt_deg"], w.key("tilt_deg"), 2)
            if math.hypot(rx, ry) >= 90.0:
                raise w.key("tilt_deg").error(
                    f"a tilt must be below 90 deg, got {math.hypot(rx, ry)}")
            tilt = (math.radians(rx), math.radians(ry))
        else:
            azimuth = math.radians(as_float(spec["limit_azimuth_deg"],
                                            w.key("limit_azimuth_deg")))
            tilt = (math.nan, math.nan)
        if "stiffness_N_per_m" in spec:
            stiffness = as_float(spec["stiffness_N_per_m"], w.key("stiffness_N_per_m"),
                                 positive=True)
        if stiffness is None:
            raise w.key("stiffness_N_per_m").error(
                "the first waypoint must give a stiffness (later ones inherit it)")
        out.append(TaskWaypoint(tilt, stiffness,
                                as_float(spec.get("dwell_s", 0.0), w.key("dwell_s"),
                                         nonnegative=True, high=MAX_DWELL_S), azimuth))
    return tuple(out)


def _parse_motor_waypoints(value: Any, where: Where) -> tuple[MotorWaypoint, ...]:
    items = as_list(value, where, min_items=1)
    out = []
    current = [0.0, 0.0, 0.0]  # an omitted axis keeps its previous value (start: zero)
    for i, item in enumerate(items):
        w = where.key(i)
        spec = as_mapping(item, w, optional=("m1_deg", "m2_deg", "m3_mm", "dwell_s"))
        if "m1_deg" in spec:
            current[0] = math.radians(as_float(spec["m1_deg"], w.key("m1_deg")))
        if "m2_deg" in spec:
            current[1] = math.radians(as_float(spec["m2_deg"], w.key("m2_deg")))
        if "m3_mm" in spec:
            current[2] = as_float(spec["m3_mm"], w.key("m3_mm")) * 1e-3
        out.append(MotorWaypoint(tuple(current),  # type: ignore[arg-type]
                                 as_float(spec.get("dwell_s", 0.0), w.key("dwell_s"),
                                          nonnegative=True, high=MAX_DWELL_S)))
    return tuple(out)


MAX_GRAVITY_M_S2 = 3 * 9.81
"""The largest gravity a scene may mount the wrist in [m/s^2] (3 g)."""
MAX_DWELL_S = 3600.0
"""The longest dwell a waypoint may ask for [s] (an hour)."""
MAX_CONE_CYCLES = 10_000.0
"""The most cycles a cone pattern may run (with the longest period, a day of motion)."""
MIN_CONE_PERIOD_S, MAX_CONE_PERIOD_S = 0.1, 600.0
"""The range of a cone's period [s]."""
MAX_CONE_AMPLITUDE_MM = 1000.0
"""A cone's largest tendon amplitude [mm] (beyond the motor range the plan names it)."""


def _parse_cone(value: Any, where: Where) -> ConePattern:
    spec = as_mapping(value, where, required=("type", "amplitude_mm", "period_s", "cycles"),
                      optional=("m3_mm",))
    as_str(spec["type"], where.key("type"), choices=("cone",))
    return ConePattern(
        amplitude_m=as_float(spec["amplitude_mm"], where.key("amplitude_mm"), positive=True,
                             high=MAX_CONE_AMPLITUDE_MM) * 1e-3,
        period_s=as_float(spec["period_s"], where.key("period_s"), positive=True,
                          low=MIN_CONE_PERIOD_S, high=MAX_CONE_PERIOD_S),
        cycles=as_float(spec["cycles"], where.key("cycles"), positive=True, high=MAX_CONE_CYCLES),
        m3_m=as_float(spec.get("m3_mm", 0.0), where.key("m3_mm")) * 1e-3,
    )


def _check_declarations(scene: Scene, where: Where) -> None:
    """The declared needs must match what the waypoints do, both ways."""
    moved: set[str] = set()
    if scene.pattern is not None:
        moved = {"M1", "M2"} | ({"M3"} if scene.pattern.m3_m != 0.0 else set())
        stiffness_moves = False
    elif scene.space == "motor":
        prev = (0.0, 0.0, 0.0)
        for wp in scene.waypoints:
            moved |= {m for m, a, b in zip(MOTOR_AXES, prev, wp.motors, strict=True) if a != b}
            prev = wp.motors
        stiffness_moves = "M3" in moved
    else:
        # A limit waypoint moves the axes its direction has a component along.
        tilts = {wp.tilt_rad if wp.limit_azimuth_rad is None else
                 (round(math.cos(wp.limit_azimuth_rad), 12),
                  round(math.sin(wp.limit_azimuth_rad), 12))
                 for wp in scene.waypoints} | {(0.0, 0.0)}
        stiffs = {wp.stiffness_N_per_m for wp in scene.waypoints}
        stiffness_moves = len(stiffs) > 1
        if any(t[0] != 0.0 for t in tilts):
            moved.add("M1")
        if any(t[1] != 0.0 for t in tilts):
            moved.add("M2")
        # Any task-space stiffness, and any tilt (which changes the tension pattern),
        # may need M3; a task scene declares it.
        moved.add("M3")
    undeclared = sorted(moved - set(scene.moves))
    if undeclared:
        raise where.key("moves").error(
            f"the waypoints move {undeclared} but 'moves' lists only {list(scene.moves)}; "
            f"allowed: a subset of {list(MOTOR_AXES)} that includes every moving axis"
        )
    if stiffness_moves and not scene.stiffness_changes:
        raise where.key("stiffness_changes").error(
            "the waypoints change the stiffness: set stiffness_changes: true")
    if not stiffness_moves and scene.stiffness_changes:
        raise where.key("stiffness_changes").error(
            "no waypoint changes the stiffness: set stiffness_changes: false")


@dataclass(frozen=True)
class SceneKey:
    """Where a scene sets one axis of one step: file, key, and the value as written.

    Attributes
    ----------
    source : str
        The scene file.
    key : str
        Dotted key path, e.g. ``"waypoints[3].stiffness_N_per_m"``.
    value : str
        The value in the file's units, e.g. ``"1e+08 N/m"`` or ``"[20, 0] deg"``.
    """

    source: str
    key: str
    value: str

    def __str__(self) -> str:
        return f"{self.source}: {self.key} = {self.value}"


def scene_key(scene: Scene, index: int, axis: int) -> SceneKey:
    """The key that sets ``axis`` of step ``index`` of ``scene`` and its written value.

    Steps are the waypoints in order (or the one ``pattern``).  Axes are the scene's
    space: task ``(rx, ry, stiffness)`` — both tilt axes are ``tilt_deg`` — or motor
    ``(M1, M2, M3)``.  A value a waypoint inherits (an omitted stiffness or motor) is
    named where it was last written.

    Raises
    ------
    IndexError
        ``index`` or ``axis`` out of range.
    """
    if not 0 <= axis < 3:
        raise IndexError(f"axis must be 0, 1 or 2, got {axis}")
    if scene.pattern is not None:
        pat = scene.pattern
        if axis == 2:
            return SceneKey(scene.source, "pattern.m3_mm", f"{pat.m3_m * 1e3:.6g} mm")
        return SceneKey(scene.source, "pattern.amplitude_mm", f"{pat.amplitude_m * 1e3:.6g} mm")
    wps = scene.waypoints
    wp = wps[index]
    if scene.space == "task" and axis < 2:
        rx, ry = (f"{math.degrees(a):.6g}" for a in wp.tilt_rad)  # type: ignore[union-attr]
        az = wp.limit_azimuth_rad  # type: ignore[union-attr]
        if az is not None:
            return SceneKey(scene.source, f"waypoints[{index}].limit_azimuth_deg",
                            f"{math.degrees(az):.6g} deg (tilt_fraction_of_limit "
                            f"{scene.tilt_fraction_of_limit:.6g}: [{rx}, {ry}] deg)")
        return SceneKey(scene.source, f"waypoints[{index}].tilt_deg", f"[{rx}, {ry}] deg")

    def value(w: TaskWaypoint | MotorWaypoint) -> float:
        return w.stiffness_N_per_m if isinstance(w, TaskWaypoint) else w.motors[axis]

    first = index
    while first > 0 and value(wps[first - 1]) == value(wp):
        first -= 1
    if isinstance(wp, TaskWaypoint):
        name, text = "stiffness_N_per_m", f"{wp.stiffness_N_per_m:.6g} N/m"
    elif axis == 2:
        name, text = "m3_mm", f"{wp.motors[2] * 1e3:.6g} mm"
    else:
        name, text = f"m{axis + 1}_deg", f"{math.degrees(wp.motors[axis]):.6g} deg"
    return SceneKey(scene.source, f"waypoints[{first}].{name}", text)


#: Largest tilt [rad] a limit search looks at (a limit beyond it is taken as this).
LIMIT_SEARCH_RAD = math.radians(60.0)


def resolve_limits(scene: Scene, limit_tilt: Callable[[float, float], float]) -> Scene:
    """Set the tilts of a scene's limit waypoints from a model's limits.

    Each waypoint written with ``limit_azimuth_deg`` gets the tilt
    ``f · limit · (cos a, sin a)``, where ``a`` is its azimuth, ``f`` the scene's
    ``tilt_fraction_of_limit`` and ``limit = limit_tilt(a, k)`` the largest tilt [rad]
    reachable along ``a`` at the waypoint's radial stiffness ``k`` [N/m] with every
    constraint holding (see :func:`limit_finder`).  Other scenes come back unchanged.

    Raises
    ------
    UnreachableTarget
        A waypoint's stiffness is not reachable even at zero tilt (``limit_tilt``
        returned NaN), or the limit is zero; the error names the scene keys as written.
    """
    from wristctl.errors import UnreachableTarget

    if not scene.needs_limits:
        return scene
    f = scene.tilt_fraction_of_limit
    assert f is not None  # parse_scene requires it with limit waypoints
    out = []
    for i, w in enumerate(scene.waypoints):
        assert isinstance(w, TaskWaypoint)
        if w.limit_azimuth_rad is None:
            out.append(w)
            continue
        a = w.limit_azimuth_rad
        limit = float(limit_tilt(a, w.stiffness_N_per_m))
        if not math.isfinite(limit) or limit <= 0.0:
            az_key, k_key = scene_key(scene, i, 0), scene_key(scene, i, 2)
            raise UnreachableTarget(
                "limit tilt",
                f"{scene.source}: waypoint {i} ({az_key.key} = "
                f"{math.degrees(a):.6g} deg, {k_key.key} = {k_key.value}): no tilt along "
                "that direction is reachable at that stiffness on this model, not even "
                "zero; give a stiffness reachable at zero tilt (wristctl workspace "
                "--tilt-deg 0 0)")
        s = f * limit
        # cos 90 deg is 6e-17, not 0: a tilt about one axis stays about that axis.
        c, n = (0.0 if abs(v) < 1e-12 else v for v in (math.cos(a), math.sin(a)))
        out.append(dataclasses.replace(w, tilt_rad=(s * c, s * n), limit_tilt_rad=limit))
    return dataclasses.replace(scene, waypoints=tuple(out))


#: Bumped when the limit search's answer changes meaning (the cache key includes it).
LIMIT_CACHE_VERSION = 1


def limit_finder(model: WristModel,
                 motor_limits: Mapping[str, tuple[float, float]] | None = None,
                 iterations: int = 12, *, cache_dir: Path | None = None
                 ) -> Callable[[float, float], float]:
    """``limit_tilt(azimuth [rad], stiffness [N/m]) -> tilt [rad]`` for :func:`resolve_limits`.

    The largest tilt along the azimuth at that radial stiffness with every constraint
    of the inverse kinematics holding (tensions, remaining tendon length, body
    contact, stability, and the motor ranges when given), by bisection to
    ``LIMIT_SEARCH_RAD / 2**iterations`` (0.015 deg at 12).  Each query starts from
    neutral (the solver's warm start forgotten), so the answer does not depend on the
    order of queries.

    Results are kept per (azimuth, stiffness) for the process and, with ``cache_dir``,
    on disk as ``limit-tilt-<key>.json`` (a search is a few hundred exact solves,
    tenths of a second on the numpy reference; a scene's run repeats the same few):
    the key hashes the configuration content, the motor limits, the query (computed
    floats as whole multiples of 1e-12 rad and 1e-9 N/m, so another CPU's last bits
    give the same key), the search's settings and the source of the statics and
    kinematics that compute the answer, so a changed model or solver never reads an
    old answer.
    """
    from wristctl.kinematics import InverseKinematics

    memo: dict[tuple[float, float], float] = {}
    solvers: list[InverseKinematics] = []

    def search(azimuth_rad: float, stiffness_N_per_m: float) -> float:
        # One solver for every query, its warm start forgotten before each: a search
        # starts from neutral as on a new solver, and the neutral state and the
        # zero-tilt stiffness profile (the model's alone) are solved once.
        if not solvers:
            solvers.append(InverseKinematics(model, motor_limits=motor_limits,
                                             progress=False))
        ik = solvers[0]
        ik.exact.forget_warm_start()
        return float(ik.max_tilt(azimuth_rad, stiffness_N_per_m,
                                 limit_rad=LIMIT_SEARCH_RAD, iterations=iterations))

    def limit_tilt(azimuth_rad: float, stiffness_N_per_m: float) -> float:
        key = (azimuth_rad, stiffness_N_per_m)
        if key not in memo:
            if cache_dir is None:
                memo[key] = search(azimuth_rad, stiffness_N_per_m)
            else:
                doc = {"config": model.config.raw,
                       "gravity_nm_s2": quantized(model.default_gravity, 1e-9),
                       "motor_limits": None if motor_limits is None
                       else {k: list(v) for k, v in sorted(motor_limits.items())},
                       "azimuth_prad": quantized([azimuth_rad], 1e-12)[0],
                       "stiffness_nN_per_m": quantized([stiffness_N_per_m], 1e-9)[0],
                       "iterations": iterations, "search_rad": LIMIT_SEARCH_RAD,
                       "version": LIMIT_CACHE_VERSION, "source": solver_source_digest()}
                memo[key] = cached_json(
                    cache_dir, "limit-tilt", doc, lambda: search(azimuth_rad, stiffness_N_per_m),
                    _nan_as_null, _null_as_nan, "the limit-tilt search")[0]
        return memo[key]

    return limit_tilt


def _nan_as_null(value: float) -> float | None:
    return None if math.isnan(value) else value


def _null_as_nan(value: float | None) -> float:
    return math.nan if value is None else float(value)
