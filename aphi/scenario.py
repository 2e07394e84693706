"""Experiment scenarios (config/scenarios/NAME.yaml): the runs of SPEC section 6.

A scenario file has the ROS ``ros__parameters`` layout so the graph nodes can take it with
``--params-file``; ROS parameters hold no nested lists, so waypoints, force steps and phases are
parallel flat lists::

    /**:
      ros__parameters:
        scenario:
          name: hybrid_push_low          # must equal the file stem
          controller: hybrid             # cascaded | impedance | hybrid | admittance
          task: push                     # push | slide
          wall: low                      # a surface of config/world.yaml (world.surfaces.NAME)
          frame: surface                 # optional: surface (F_S, origin at the surface's point) | world
          duration: 28.0                 # s
          seed: 0
          waypoints:
            times: [0.0, 6.0, 14.0]      # s, strictly increasing, the first 0
            positions: [0, -2.5, 0,  0, -0.2, 0,  0, 0.05, 0]   # m, in `frame`, 3 per waypoint
            yaws_deg: [0.0, 0.0, 0.0]    # deg, one per waypoint, in [-720, 720] (continuous: a turn
                                         # through +-180 deg goes beyond it; surface: about z_W
                                         # from x_S's heading)
          force_steps:
            times: [0.0, 24.0]           # s
            forces: [0, -4, 0,  0, 0, 0] # N, in `frame`, 3 per step (force ON the robot: push: f_S,y < 0)
          phases:
            names: [approach, push, retract]
            times: [0.0, 11.0, 24.0]
          overrides:                     # optional, each key optional
            N: 10
            T_st: 0.1
            thrust_max: 13.0             # N, controller's upper thrust bound (gamma_max)
            attitude: quaternion         # euler | quaternion (nmpc.attitude)
            weights:                     # output-weight groups of this controller, each optional
              force: [1.0e-4, 1.0e-4, 1.0e-4]   # replaces nmpc.weights.<controller>.force
          feasibility:                   # optional (aphi/push_limit.py): what an infeasible push does
            on_infeasible: limit_push    # fly (default: as written) | limit_push (hybrid, frame: surface)
            push_margin: 0.8             # limit_push: this fraction of the largest feasible level push

:func:`load_scenario` returns a frozen :class:`Scenario`; every bad field raises
:class:`~aphi_base.errors.ConfigError` naming it (``scenario.waypoints.positions``);
an unknown name raises ConfigError listing the valid names.

Each override is checked against the schema entry of the ``nmpc`` parameter it replaces
(config/schema/nmpc.yaml: ``N`` as ``nmpc.N``, a weight group as ``nmpc.weights.<controller>.<group>``)
when the file is loaded, and the overridden NMPC parameters are validated again, cross-field rules
included, when :meth:`Scenario.apply_overrides` applies them.

Frames.  With ``frame: surface`` the waypoints are tip positions in F_S with the origin at the
surface's point (y_S into the surface: y = 0 is the face), the yaws are taken from the heading of
x_S, and the force steps are in F_S; the same file then flies against any surface named by
``wall``, and the run starts at the first waypoint.  With ``frame: world`` (the default) waypoints
and forces are in F_W and the run starts at ``world.start_position``.  :meth:`Scenario.in_world`
turns either into the task the controllers get (waypoints in F_W, forces in F_S); with R_S = I
the rotation is skipped, so the thesis walls give exactly the floats of the world-frame files.

``overrides.weights`` replaces whole weight groups (3 values each, the units of
config/controllers.yaml) of the scenario's own controller; the group names are those of
:data:`~aphi_control.core.nmpc_config.WEIGHT_GROUPS` for that controller (a hybrid scenario
may set ``force``, a cascaded one may not).  It exists for runs whose task the thesis weights
cannot serve as the thesis describes (each use is documented in its scenario file);
:meth:`Scenario.nmpc_parameters` gives every override as ``nmpc`` node parameters.
"""
from __future__ import annotations

import copy
import dataclasses
import math
import os
from dataclasses import dataclass
from pathlib import Path

from aphi_base.config_reader import Reader, config_dir, load_ros_parameters
from aphi_base.errors import ConfigError
from aphi_base.schema import load_schema
from aphi_control.core.nmpc_config import CONTROLLERS, WEIGHT_GROUPS, NmpcParams
from aphi_base.trajectory import Waypoint, WaypointTrajectory
from aphi import predictive_overrides
from aphi import push_limit

TASKS = ("push", "slide")
FRAMES = ("surface", "world")
PHASES = ("approach", "push", "slide", "retract")
SCENARIO_DIR_NAME = "scenarios"
_KNOWN_KEYS = {"name", "description", "thesis_figure", "controller", "task", "wall", "frame", "duration", "seed",
               "waypoints", "force_steps", "phases", "overrides", "plant", "disturbances", push_limit.BLOCK}
SIM_BLOCKS = ("plant", "disturbances")
"""Scenario blocks of the simulated world only (config/schema/plant.yaml, disturbances.yaml): over
the packaged values, checked by the same schema entries and rules."""
_OVERRIDE_KEYS = {"N", "T_st", "thrust_max", "attitude", "weights", *predictive_overrides.KEYS}


@dataclass(frozen=True)
class Scenario:
    """One experiment: controller, task, wall, references and NMPC overrides."""

    name: str
    """Scenario name (the file stem)."""
    controller: str
    """'cascaded', 'impedance' or 'hybrid'."""
    task: str
    """'push' or 'slide' (push-and-slide)."""
    wall: str
    """The surface of the run (a key of world.surfaces; the thesis: 'low' mu = 0.1, 'high' mu = 1)."""
    duration_s: float
    """Simulated time (s)."""
    seed: int
    """Default seed of the sensor noise."""
    waypoint_times_s: tuple[float, ...]
    """Waypoint times (s)."""
    waypoint_positions_m: tuple[tuple[float, float, float], ...]
    """End-effector waypoints in ``frame`` (m; F_W once :meth:`in_world` resolved them)."""
    waypoint_yaws_deg: tuple[float, ...]
    """Yaw reference per waypoint (deg; about z_W from x_S's heading in the surface frame)."""
    force_steps: tuple[tuple[float, tuple[float, float, float]], ...]
    """(t (s), f_r (N)): force reference from t on, in ``frame`` (F_S once resolved)."""
    phases: tuple[tuple[float, str], ...]
    """(t_start (s), name): task phases."""
    N: int | None = None
    """Override of the number of shooting intervals (None: controllers.yaml)."""
    T_st: float | None = None
    """Override of the shooting interval (s)."""
    thrust_max_n: float | None = None
    """Override of the controller's upper thrust bound gamma_max (N)."""
    attitude: str | None = None
    """Override of the NMPC's attitude representation, 'euler' or 'quaternion' (None: controllers.yaml)."""
    weights: tuple[tuple[str, tuple[float, float, float]], ...] = ()
    """Overrides of the controller's output-weight groups: (group, 3 weights), in the units of
    config/controllers.yaml (e.g. ``force`` in N^-2); empty: the controllers.yaml weights."""
    frame: str = "world"
    """'surface' or 'world': the frame of the waypoints and forces of the file; 'resolved' once
    :meth:`in_world` gave waypoints in F_W and forces in F_S."""
    sim_blocks: tuple[tuple[str, tuple], ...] = ()
    """The ``plant:`` and ``disturbances:`` blocks as given: ((block, ((key, value), ...)), ...)."""
    start_pose: tuple[tuple[float, float, float], float] | None = None
    """Resolved surface-frame tasks: (tip position F_W (m), yaw (deg)) at t = 0 (the first
    waypoint); None: world.start_position."""
    description: str = ""
    """What the run reproduces."""
    thesis_figure: str = ""
    """The thesis figure it corresponds to."""
    predictive: tuple[tuple[str, object], ...] = ()
    """Overrides of the issue-13 options (contact prediction, impact model, friction, interaction
    constraints): ((``nmpc.*`` key, value), ...) (:mod:`aphi.predictive_overrides`)."""
    push_limit: "push_limit.PushLimit | None" = None
    """The ``feasibility:`` block (:mod:`aphi.push_limit`; None: fly the task as written)."""
    push_requested_n: float | None = None
    """Set when ``push_limit`` limited the push: the push the file asked for (N)."""
    source: str = "<dict>"
    """File it was read from."""

    # ------------------------------------------------------------------ derived

    @property
    def has_force_reference(self) -> bool:
        """Only the hybrid controller tracks a force reference."""
        return self.controller == "hybrid"

    @property
    def force_reference_y_n(self) -> float:
        """The most negative f_r,y of the force steps (N): the commanded push."""
        ys = [f[1] for _, f in self.force_steps]
        return min(ys) if ys else 0.0

    @property
    def push_n(self) -> float:
        """The deepest push the force steps ask for (N, >= 0): -f_r,y at its most negative."""
        return abs(min(0.0, self.force_reference_y_n))

    def phase_interval(self, name: str) -> tuple[float, float] | None:
        """[start, end) of a phase (end = next phase start or the duration), None if absent."""
        for i, (t0, n) in enumerate(self.phases):
            if n == name:
                t1 = self.phases[i + 1][0] if i + 1 < len(self.phases) else self.duration_s
                return t0, t1
        return None

    def in_world(self, surface) -> "Scenario":
        """This task against ``surface`` (SurfaceParams): waypoints in F_W, yaws from z_W, forces
        in F_S (``frame = 'resolved'``); a surface-frame task also gets its ``start_pose``.  R_S = I
        skips the rotation (exact floats).  Idempotent."""
        if self.frame == "resolved":
            return self
        if self.frame == "surface":
            pos = tuple(tuple(float(x) for x in surface.point_to_world(p)) for p in self.waypoint_positions_m)
            heading = 0.0 if surface.is_identity else math.degrees(surface.heading_rad)
            yaws = tuple(_wrap_deg(y + heading) if heading else y for y in self.waypoint_yaws_deg)
            forces = self.force_steps
            start = (pos[0], yaws[0])
        else:
            pos, yaws, start = self.waypoint_positions_m, self.waypoint_yaws_deg, None
            forces = self.force_steps if surface.is_identity else tuple(
                (t, tuple(float(x) for x in surface.vector_to_surface(f))) for t, f in self.force_steps)
        return dataclasses.replace(self, waypoint_positions_m=pos, waypoint_yaws_deg=yaws, force_steps=forces,
                                   frame="resolved", start_pose=start)

    def trajectory(self) -> WaypointTrajectory:
        """The maneuver of this scenario in F_W; a surface-frame task must be resolved first
        (:meth:`in_world`: ConfigError otherwise)."""
        if self.frame == "surface":
            raise ConfigError(self.source, "scenario.frame", self.frame,
                              "a task resolved against its surface first (Scenario.in_world)")
        wps = [Waypoint(t, p, math.radians(y)) for t, p, y in
               zip(self.waypoint_times_s, self.waypoint_positions_m, self.waypoint_yaws_deg)]
        return WaypointTrajectory(wps, force_steps=list(self.force_steps), phases=list(self.phases),
                                  source=self.source)

    def sim_parameters(self) -> dict:
        """``{"plant": {...}, "disturbances": {...}}``: the packaged values (with -p overrides) with
        this scenario's blocks over them (what the simulator and the rotorcraft's ESC run with)."""
        from aphi_base.config_reader import config_dir, load_ros_parameters, with_overrides

        base = with_overrides(load_ros_parameters(config_dir() / "world.yaml"))
        out = {b: copy.deepcopy(base.get(b, {})) for b in SIM_BLOCKS}
        for block, items in self.sim_blocks:
            out[block].update({k: list(v) if isinstance(v, tuple) else v for k, v in items})
        return out

    def surface(self):
        """The :class:`~aphi_base.params.SurfaceParams` of this run's wall (:func:`scenario_world`)."""
        return scenario_world(self).wall

    def plant(self):
        """The :class:`~aphi_sim.core.plant.PlantParams` of this run."""
        from aphi_sim.core.plant import plant_from_params

        return plant_from_params(self.sim_parameters(), self.source)

    def disturbances(self):
        """The :class:`~aphi_sim.core.plant.DisturbanceParams` of this run."""
        from aphi_sim.core.plant import disturbances_from_params

        return disturbances_from_params(self.sim_parameters(), self.source)

    def apply_overrides(self, nmpc: NmpcParams) -> NmpcParams:
        """``nmpc`` with this scenario's N, T_st, thrust_max and weight groups applied, validated
        again (:meth:`NmpcParams.with_overrides`: the schema and the cross-field rules, e.g.
        T_st >= T_s); ConfigError names this scenario file and the ``scenario.overrides`` key."""
        changes = {}
        if self.weights:
            if nmpc.controller != self.controller:
                raise ConfigError(self.source, "scenario.overrides.weights", dict(self.weights),
                                  f"NMPC parameters of the scenario's controller {self.controller!r} "
                                  f"(got {nmpc.controller!r})")
            w = list(nmpc.weights)
            groups = WEIGHT_GROUPS[self.controller]
            for group, values in self.weights:
                i = 3 * groups.index(group)
                w[i:i + 3] = values
            changes["weights"] = tuple(w)
        if self.N is not None:
            changes["N"] = self.N
        if self.T_st is not None:
            changes["T_st"] = self.T_st
        if self.thrust_max_n is not None:
            changes["thrust_max_n"] = self.thrust_max_n
        if self.attitude is not None:
            changes["attitude"] = self.attitude
        if not changes and not self.predictive:
            return nmpc
        try:
            changes.update(predictive_overrides.changes(nmpc, self.predictive, self.source))
            return nmpc.with_overrides(source=self.source, **changes)
        except ConfigError as e:
            raise ConfigError(self.source, _override_key(e.key), e.value, e.expected) from None

    def nmpc_parameters(self) -> dict:
        """The ``nmpc`` node parameters this scenario sets: the controller and every override
        (``weights`` nested as in config/controllers.yaml: ``weights.<controller>.<group>``)."""
        out: dict = {"controller": self.controller}
        if self.N is not None:
            out["N"] = int(self.N)
        if self.T_st is not None:
            out["T_st"] = float(self.T_st)
        if self.thrust_max_n is not None:
            out["thrust_max"] = float(self.thrust_max_n)
        if self.attitude is not None:
            out["attitude"] = self.attitude
        if self.weights:
            out["weights"] = {self.controller: {g: [float(v) for v in vals] for g, vals in self.weights}}
        out.update(predictive_overrides.node_parameters(self.predictive))
        return out


def _wrap_deg(a: float) -> float:
    """``a`` (deg) wrapped into [-180, 180)."""
    return (a + 180.0) % 360.0 - 180.0


def _override_key(key: str) -> str:
    """An ``nmpc.*`` parameter as the ``scenario.overrides`` key that sets it."""
    for k in ("N", "T_st", "thrust_max", "attitude"):
        if key == f"nmpc.{k}":
            return f"scenario.overrides.{k}"
    parts = key.split(".")
    if key.startswith("nmpc.weights.") and len(parts) >= 4:
        return "scenario.overrides.weights." + ".".join(parts[3:])
    if parts[0] == "nmpc" and len(parts) >= 2 and parts[1] in predictive_overrides.KEYS:
        return "scenario.overrides." + ".".join(parts[1:])
    return key


# ---------------------------------------------------------------------- loading


def scenario_dir() -> Path:
    """config/scenarios of the package."""
    return config_dir() / SCENARIO_DIR_NAME


SUITES = ("thesis", "robustness")
"""Scenario suites: the thesis campaign (config/scenarios/*.yaml) and config/scenarios/<suite>/."""


def list_scenarios(suite: str = "thesis") -> list[str]:
    """Names of the scenario files of ``suite``, sorted."""
    d = scenario_dir() if suite == "thesis" else scenario_dir() / suite
    return sorted(p.stem for p in d.glob("*.yaml")) if d.is_dir() else []


def _scenario_path(name: str) -> Path | None:
    """config/scenarios/NAME.yaml, else the suite folder holding NAME.yaml (None: no such file)."""
    for d in (scenario_dir(), *(scenario_dir() / s for s in SUITES[1:])):
        if (d / f"{name}.yaml").is_file():
            return d / f"{name}.yaml"
    return None


_SCENARIO_OVERRIDES: dict = {}
"""``-p scenario.*`` overrides of this process, nested under ``scenario`` (aphi.overrides)."""


def set_scenario_overrides(nested: dict) -> None:
    """Replace the overrides every :func:`load_scenario` applies over the file's ``scenario``."""
    _SCENARIO_OVERRIDES.clear()
    _SCENARIO_OVERRIDES.update(nested)


def _merge_into(dst: dict, src: dict) -> None:
    for k, v in src.items():
        if isinstance(v, dict) and isinstance(dst.get(k), dict):
            _merge_into(dst[k], v)
        else:
            dst[k] = v


def load_scenario(name_or_path: str | os.PathLike) -> Scenario:
    """A scenario by name (config/scenarios/NAME.yaml) or by path to a YAML file, with this
    process's ``-p scenario.*`` overrides over the file's values (:func:`set_scenario_overrides`)."""
    s = str(name_or_path)
    path = Path(s)
    if not (s.endswith((".yaml", ".yml")) or os.sep in s or path.is_file()):
        found = _scenario_path(s)
        if found is None:
            raise ConfigError("scenarios", "scenario", s, f"one of {list_scenarios()} or of a suite {list(SUITES[1:])}")
        path = found
    params = load_ros_parameters(path)
    source = str(path)
    if _SCENARIO_OVERRIDES and isinstance(params.get("scenario"), dict):
        _merge_into(params["scenario"], copy.deepcopy(_SCENARIO_OVERRIDES))
        source = f"{path} (with -p scenario overrides)"
    sc = scenario_from_params(params, source, expected_name=path.stem)
    sc = dataclasses.replace(sc, source=str(path)) if source != str(path) else sc
    return _limit_push(sc)


def _limit_push(sc: Scenario) -> Scenario:
    """``sc`` with its ``feasibility: {on_infeasible: limit_push}`` applied (:mod:`aphi.push_limit`)."""
    if sc.push_limit is None or sc.push_limit.on_infeasible != "limit_push":
        return sc
    from aphi_base.params import load_robot
    from aphi_control.core.nmpc_config import load_nmpc
    from aphi import feasibility

    report = feasibility.for_scenario(sc, load_robot(), sc.apply_overrides(load_nmpc(controller=sc.controller)), None)
    return push_limit.limited(sc, report)


def scenario_from_params(params, source: str = "<dict>", expected_name: str | None = None) -> Scenario:
    """Build a :class:`Scenario` from a ``ros__parameters`` mapping holding ``scenario``."""
    r = Reader(params, source).section("scenario")
    for k in r.keys():
        if k not in _KNOWN_KEYS:
            raise r.error(k, r.raw(k), f"a known scenario key ({sorted(_KNOWN_KEYS)})")
    name = r.string("name")
    if expected_name is not None and name != expected_name:
        raise r.error("name", name, f"the file stem {expected_name!r}")
    controller = r.string("controller", choices=CONTROLLERS)
    task = r.string("task", choices=TASKS)
    wall = r.string("wall")  # a key of world.surfaces: checked against the world of the run
    frame = r.string("frame", choices=FRAMES) if r.has("frame") else "world"
    duration = r.number("duration", positive=True, hi=600.0)
    seed = r.integer("seed", lo=0)
    times, positions, yaws = _waypoints(r.section("waypoints"), duration)
    force_steps = _force_steps(r.section("force_steps"))
    phases = _phases(r.section("phases"), task)
    overrides = _overrides(r.section("overrides"), controller, source) if r.has("overrides") else {}
    description = r.string("description") if r.has("description") else ""
    figure = r.string("thesis_figure") if r.has("thesis_figure") else ""
    blocks = _sim_blocks(r, source)
    limit = push_limit.parse(r, controller, frame)
    return Scenario(name=name, controller=controller, task=task, wall=wall, duration_s=duration, seed=seed,
                    waypoint_times_s=times, waypoint_positions_m=positions, waypoint_yaws_deg=yaws,
                    force_steps=force_steps, phases=phases, **overrides, frame=frame, sim_blocks=blocks,
                    push_limit=limit,
                    description=description,
                    thesis_figure=figure, source=source)


def _sim_blocks(r: Reader, source: str) -> tuple:
    """The ``plant:`` / ``disturbances:`` blocks, each checked over the packaged values by the schema
    (entries and rules); ConfigError naming ``scenario.<block>.<key>``."""
    from aphi_sim.core.plant import disturbances_from_params, plant_from_params

    given = []
    for block in SIM_BLOCKS:
        if not r.has(block):
            continue
        raw = r.raw(block)
        if not isinstance(raw, dict):
            raise r.error(block, raw, "a mapping of its keys (config/schema/" + block + ".yaml)")
        given.append((block, tuple((k, tuple(v) if isinstance(v, list) else v) for k, v in raw.items())))
    if not given:
        return ()
    probe = Scenario(name="-", controller="hybrid", task="push", wall="-", duration_s=1.0, seed=0,
                     waypoint_times_s=(), waypoint_positions_m=(), waypoint_yaws_deg=(), force_steps=(),
                     phases=(), sim_blocks=tuple(given), source=source)
    try:
        params = probe.sim_parameters()
        plant_from_params(params, source)
        disturbances_from_params(params, source)
    except ConfigError as e:
        raise ConfigError(source, "scenario." + e.key, e.value, e.expected) from None
    return tuple(given)


def _increasing(section: Reader, key: str, times) -> None:
    if any(b <= a for a, b in zip(times, times[1:])):
        raise section.error(key, list(times), "strictly increasing times")


def _waypoints(w: Reader, duration: float):
    """(times (s), positions in F_W (m), yaws (deg)) of ``scenario.waypoints``: the first at
    t = 0, strictly increasing, within the duration, 3 positions and one yaw per time."""
    times = w.vector("times", nonnegative=True)
    if times[0] != 0.0:
        raise w.error("times", list(times), "a first waypoint at t = 0")
    _increasing(w, "times", times)
    if times[-1] > duration:
        raise w.error("times", list(times), f"times within the duration {duration} s")
    flat = w.vector("positions", 3 * len(times))
    positions = tuple(tuple(flat[3 * i:3 * i + 3]) for i in range(len(times)))
    # a continuous reference: a turn through +-180 deg goes beyond it (interpolated, never wrapped)
    yaws = w.vector("yaws_deg", len(times), lo=-720.0, hi=720.0)
    return times, positions, yaws


def _force_steps(fs: Reader):
    """((t (s), f_r in F_S (N)), ...) of ``scenario.force_steps``, times strictly increasing."""
    f_times = fs.vector("times", nonnegative=True)
    _increasing(fs, "times", f_times)
    f_flat = fs.vector("forces", 3 * len(f_times), lo=-50.0, hi=50.0)
    return tuple((f_times[i], tuple(f_flat[3 * i:3 * i + 3])) for i in range(len(f_times)))


def _phases(ph: Reader, task: str):
    """((t_start (s), name), ...) of ``scenario.phases``: known names, times strictly
    increasing, and the phases the task needs (push; push and slide)."""
    names = ph.raw("names")
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise ph.error("names", names, "a non-empty list of phase names")
    for i, n in enumerate(names):
        if n not in PHASES:
            raise ph.error(f"names[{i}]", n, f"one of {list(PHASES)}")
    p_times = ph.vector("times", len(names), nonnegative=True)
    _increasing(ph, "times", p_times)
    needed = ("push",) if task == "push" else ("push", "slide")
    for n in needed:
        if n not in names:
            raise ph.error("names", names, f"a '{n}' phase for task {task!r}")
    return tuple(zip(p_times, names))


def _overrides(o: Reader, controller: str, source: str) -> dict:
    """The :class:`Scenario` fields set by ``scenario.overrides`` (``N``, ``T_st``,
    ``thrust_max_n``, ``attitude``, ``weights``), each checked against the schema entry of the ``nmpc``
    parameter it replaces."""
    for k in o.keys():
        if k not in _OVERRIDE_KEYS:
            raise o.error(k, o.raw(k), f"one of {sorted(_OVERRIDE_KEYS)}")
    schema = load_schema()
    out: dict = {}
    for key, field_name in (("N", "N"), ("T_st", "T_st"), ("thrust_max", "thrust_max_n"), ("attitude", "attitude")):
        if o.has(key):
            out[field_name] = schema.check_value(f"nmpc.{key}", o.raw(key), source, o.key(key))
    if o.has("weights"):
        wr = o.section("weights")
        groups = WEIGHT_GROUPS[controller]
        if not wr.keys():
            raise o.error("weights", {}, f"a mapping of weight groups of the {controller} controller "
                                         f"({list(groups)})")
        weights = []
        for g in wr.keys():
            if g not in groups:
                raise wr.error(g, wr.raw(g), f"a weight group of the {controller} controller ({list(groups)})")
            values = schema.check_value(f"nmpc.weights.{controller}.{g}", wr.raw(g), source, wr.key(g))
            weights.append((g, tuple(values)))
        out["weights"] = tuple(weights)
    items = predictive_overrides.parse(o, schema, source)  # issue 13
    if items:
        out["predictive"] = items
    return out


# ---------------------------------------------------------------------- the world of a scenario


def _merge(base: dict, extra: dict) -> dict:
    """``extra`` merged over ``base`` (nested mappings merged, other values replaced)."""
    out = dict(base)
    for k, v in extra.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def scenario_world(scenario: Scenario, extra: dict | None = None):
    """config/world.yaml with the scenario's wall and any ``world`` / ``contact`` parameters the
    scenario file sets beside ``scenario`` (e.g. ``world.start_position``), then ``extra``
    (the same layout, e.g. ``{"world": {"start_position": [0, 2.4, 1.5]}}``) over them.

    The graph takes the scenario file as a ``--params-file`` of every node, so such parameters
    reach its simulator; this gives the in-process run the same world.  A surface-frame task starts
    at its first waypoint (:meth:`~aphi.scenario.Scenario.in_world`) unless ``world.start_position``
    is given here; an unknown ``scenario.wall`` is a ConfigError naming it.
    """
    from aphi_base.config_reader import config_dir, load_ros_parameters, with_overrides
    from aphi_base.errors import ConfigError
    from aphi_base.params import load_world, world_from_params

    found = {}
    if scenario.source and Path(scenario.source).is_file():
        params = load_ros_parameters(scenario.source)
        found = {k: params[k] for k in ("world", "contact") if isinstance(params.get(k), dict)}
    extra = _merge(found, extra or {})
    world = load_world() if not extra else world_from_params(
        _merge(with_overrides(load_ros_parameters(config_dir() / "world.yaml")), extra), scenario.source)
    try:
        world = world.with_wall(scenario.wall)
    except ConfigError as e:
        raise ConfigError(scenario.source, "scenario.wall", scenario.wall, e.expected) from None
    start = scenario.in_world(world.wall).start_pose
    if start is not None and "start_position" not in extra.get("world", {}):
        world = world.with_start(*start)
    return world
