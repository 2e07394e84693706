"""The in-process closed loop of a scenario: its world, controller, estimator and F/T filter."""
from __future__ import annotations

from aphi_base.errors import AphiError
from aphi.scenario import Scenario, scenario_world  # noqa: F401 - scenario_world re-exported for callers


def _plant_objects(scenario: Scenario, robot, world, sensors, seed: int, T_s: float) -> dict:
    """``simulator`` / ``rotorcraft`` of :class:`~aphi.harness.ClosedLoop` for a scenario whose plant
    departs from the model or that has disturbances (none otherwise: the loop builds its own).
    The controllers keep ``robot``; the simulator runs the plant's, the rotorcraft's ESC its time
    constant (the rotorcraft still converts thrust to speed with the model's c_f)."""
    import dataclasses

    from aphi_control.core.rotorcraft import Rotorcraft, load_rotorcraft_params
    from aphi_sim.core.plant import plant_robot
    from aphi_sim.core.simulator import Simulator

    plant, dist = scenario.plant(), scenario.disturbances()
    sim_robot = plant_robot(robot, plant)
    out: dict = {}
    if sim_robot is not robot or not dist.empty:
        out["simulator"] = Simulator(sim_robot, world, sensors, seed=seed, com_offset_m=plant.com_offset_m,
                                     disturbances=dist)
    if plant.esc_time_constant_s != 0.0:
        esc_robot = dataclasses.replace(robot, esc=sim_robot.esc)
        out["rotorcraft"] = Rotorcraft(esc_robot, load_rotorcraft_params(
            control_period_s=T_s, physics_step_s=world.contact.timestep_s, imu_rate_hz=sensors.imu.rate_hz))
    return out


def build_closed_loop(scenario: Scenario, seed: int, truth: bool = False, *, faults=(), observers=(),
                      safety=None, world_extra: dict | None = None, admittance=None):
    """(ClosedLoop, robot, nmpc) for ``scenario``: its controller, wall, overrides and feedback, with
    ``faults`` injected and ``observers`` called every step (see :class:`~aphi.harness.ClosedLoop`).

    ``world_extra``: world parameters over the scenario's (:func:`scenario_world`);
    ``admittance``: the admittance M, D, K (cascaded outer loop, predictive admittance) instead of config's."""
    from aphi_control.core.controllers import make_controller
    from aphi_control.core.nmpc_config import load_admittance, load_nmpc
    from aphi_base.params import load_robot, load_sensors
    from aphi.harness import ClosedLoop

    robot = load_robot()
    world = scenario_world(scenario, world_extra)
    scenario = scenario.in_world(world.wall)  # waypoints in F_W, forces in F_S
    sensors = load_sensors()
    nmpc = scenario.apply_overrides(load_nmpc(controller=scenario.controller))
    uses_admittance = scenario.controller in ("cascaded", "admittance")
    if uses_admittance and admittance is None:
        admittance = load_admittance()
    controller = make_controller(robot, nmpc, admittance if uses_admittance else None,
                                 R_S=world.wall.R_world_surface,  # the model, switch, admittance in F_S
                                 surface_mu=world.wall.friction,  # friction prediction (issue 13)
                                 surface_point_m=world.wall.point_m)  # the contact prediction's surface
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
    kwargs.update(_plant_objects(scenario, robot, world, sensors, seed, nmpc.T_s))
    loop = ClosedLoop(robot, world, sensors, controller, scenario.trajectory(), T_s=nmpc.T_s, N=nmpc.N,
                      T_st=nmpc.T_st, feedback="truth" if truth else "estimated", seed=seed, faults=faults,
                      observers=observers, safety=safety, **kwargs)
    return loop, robot, nmpc
