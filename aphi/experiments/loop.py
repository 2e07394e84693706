"""The in-process closed loop of a scenario: its world, controller, estimator and F/T filter."""
from __future__ import annotations

from pathlib import Path

from aphi_base.errors import AphiError
from aphi.scenario import Scenario


def _merge(base: dict, extra: dict) -> dict:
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


def build_closed_loop(scenario: Scenario, seed: int, truth: bool = False, *, faults=(), observers=(),
                      safety=None, world_extra: dict | None = None, admittance=None):
    """(ClosedLoop, robot, nmpc) for ``scenario``: its controller, wall, overrides and feedback, with
    ``faults`` injected and ``observers`` called every step (see :class:`~aphi.harness.ClosedLoop`).

    ``world_extra``: world parameters over the scenario's (:func:`scenario_world`);
    ``admittance``: the cascaded controller's outer-loop parameters instead of config's."""
    from aphi_control.core.controllers import make_controller
    from aphi_control.core.nmpc_config import load_admittance, load_nmpc
    from aphi_base.params import load_robot, load_sensors
    from aphi.harness import ClosedLoop

    robot = load_robot()
    world = scenario_world(scenario, world_extra)
    scenario = scenario.in_world(world.wall)  # waypoints in F_W, forces in F_S
    sensors = load_sensors()
    nmpc = scenario.apply_overrides(load_nmpc(controller=scenario.controller))
    if scenario.controller == "cascaded" and admittance is None:
        admittance = load_admittance()
    controller = make_controller(robot, nmpc, admittance if scenario.controller == "cascaded" else None,
                                 R_S=world.wall.R_world_surface)  # the model, switch, admittance in F_S
    kwargs = {}
    if not truth:
        try:
            from aphi_control.core.estimator import Eskf, load_estimator_params
            from aphi_control.core.ft_filter import FtFilter, load_ft_filter_params
        except ImportError as exc:  # pragma: no cover - only while the estimator is being written
            raise AphiError(f"estimated feedback needs the pom and ft_bridge cores ({exc}); use --truth") from exc
        ft = FtFilter(load_ft_filter_params())
        ft.tare()  # average the first tare_samples raw samples (level hover, no contact) into the bias
        kwargs = {"estimator": Eskf(load_estimator_params()), "ft_filter": ft}
    loop = ClosedLoop(robot, world, sensors, controller, scenario.trajectory(), T_s=nmpc.T_s, N=nmpc.N,
                      T_st=nmpc.T_st, feedback="truth" if truth else "estimated", seed=seed, faults=faults,
                      observers=observers, safety=safety, **kwargs)
    return loop, robot, nmpc
