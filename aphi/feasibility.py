"""Before a run: can the rotors hold the requested force and motion on this surface with this plant?

A static check at level attitude (roll = pitch = 0, the yaw of the task's contact phase), the one
the thesis reasons with (Section 5: the level push is limited to about 7.8 N): the thrusts gamma
(n,) = G^-1 [R^T f_rot; tau_rot] that balance

- gravity on the simulated mass (the plant's),
- the push: the contact force ON the robot is -F_n y_S (F_n: the hybrid force reference, or the
  compliance controllers' expected force K d with d the deepest desired penetration),
- the slide friction mu F_n against the slide direction (x_S), slide tasks only,
- each disturbance at its peak (step, gust: forces_N; turbulence: 3 sigma) with either sign,

with the contact force acting at the tip (lever o_BE - com_offset) must lie in
[thrust_min, s_f thrust_max] (the controller's upper bound, scaled by the plant's thrust
coefficient).  The report also gives the largest level push F_n,max on that surface.  An
infeasible run still runs; metrics.json carries the report (``feasibility``).
"""
from __future__ import annotations

import math

import numpy as np

from aphi_base.allocation import allocate

BISECTION_STEPS = 40
PUSH_SEARCH_MAX_N = 100.0


def _level(yaw_rad: float) -> np.ndarray:
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _thrusts(robot, R, lever_b, f_contact_w, f_other_w) -> np.ndarray:
    """Thrusts (n,) balancing gravity, the contact force (F_W, at the tip) and other forces at the CoM."""
    g = np.array([0.0, 0.0, -robot.mass_kg * robot.gravity_mps2])
    f_rot_w = -(g + f_contact_w + f_other_w)
    tau_rot_b = -np.cross(lever_b, R.T @ f_contact_w)
    return allocate(robot, np.concatenate([R.T @ f_rot_w, tau_rot_b]))


def _within(gamma, lo: float, hi: float) -> bool:
    return bool(np.all(gamma >= lo - 1e-9) and np.all(gamma <= hi + 1e-9))


def required_push_n(scenario, surface, compliance) -> float:
    """F_n (N) the task asks for: |min f_r,y| (hybrid; ``compliance`` None) or K d (cascaded,
    impedance: ``compliance`` = (M, D, K) on the normal)."""
    comp = compliance
    if comp is None:
        return scenario.push_n
    depth = max(0.0, max(float(surface.normal_distance(p)) for p in scenario.waypoint_positions_m))
    return comp[2] * depth


def _disturbance_peaks(dist) -> list[np.ndarray]:
    peaks = [np.zeros(3)]
    for kind, f in zip(dist.kinds, dist.forces_N):
        f = np.asarray(f, dtype=float) * (3.0 if kind == "turbulence" else 1.0)
        peaks += [f, -f] if kind == "turbulence" else [f]
    return peaks


def check(scenario, *, robot, nmpc, surface, plant, sim_robot, disturbances, compliance) -> dict:
    """The feasibility report of the resolved ``scenario`` (waypoints in F_W) on ``surface``."""
    yaw = math.radians(scenario.waypoint_yaws_deg[min(2, len(scenario.waypoint_yaws_deg) - 1)])
    R = _level(yaw)
    lever = robot.o_body_ee_array - np.asarray(plant.com_offset_m, dtype=float)
    lo, hi = robot.rotors.thrust_min_n, nmpc.thrust_max_n * plant.thrust_coefficient_scale
    n, x_s = surface.normal_world, surface.R_world_surface[:, 0]
    mu = surface.friction if scenario.task == "slide" else 0.0

    def ok(f_n: float, extra) -> tuple[bool, np.ndarray]:
        f_c = -f_n * n - mu * f_n * x_s
        gam = _thrusts(sim_robot, R, lever, f_c, extra)
        return _within(gam, lo, hi), gam

    f_req = required_push_n(scenario, surface, compliance)
    results = [ok(f_req, d) for d in _disturbance_peaks(disturbances)]
    feasible = all(r[0] for r in results)
    gam = np.concatenate([r[1] for r in results])
    a, b = 0.0, PUSH_SEARCH_MAX_N
    if not ok(0.0, np.zeros(3))[0]:
        b = 0.0
    for _ in range(BISECTION_STEPS):
        m = 0.5 * (a + b)
        a, b = (m, b) if ok(m, np.zeros(3))[0] else (a, m)
    return {"feasible": feasible, "push_required_N": f_req, "push_max_level_N": a, "friction": surface.friction,
            "thrust_range_N": [float(np.min(gam)), float(np.max(gam))], "thrust_limits_N": [lo, hi],
            "surface": surface.name, "inclination_deg": surface.inclination_deg,
            "mass_kg": sim_robot.mass_kg}


def text(report: dict) -> str:
    """One line for the console."""
    r = report
    return (f"feasibility: {'feasible' if r['feasible'] else 'INFEASIBLE'} on {r['surface']} "
            f"(push {r['push_required_N']:.2f} N of at most {r['push_max_level_N']:.2f} N at level attitude, "
            f"mu {r['friction']:g}, thrusts {r['thrust_range_N'][0]:.2f}..{r['thrust_range_N'][1]:.2f} N "
            f"within [{r['thrust_limits_N'][0]:g}, {r['thrust_limits_N'][1]:.3g}] N)")


def for_scenario(scenario, robot, nmpc, compliance) -> dict:
    """:func:`check` with the scenario's world, plant and disturbances; ``compliance``: (M, D, K) on
    the normal of a cascaded / impedance run (aphi.experiments.metrics.scenario_compliance), else None."""
    from aphi_sim.core.plant import plant_robot

    surface = scenario.surface()
    plant = scenario.plant()
    return check(scenario.in_world(surface), robot=robot, nmpc=nmpc, surface=surface, plant=plant,
                 sim_robot=plant_robot(robot, plant), disturbances=scenario.disturbances(), compliance=compliance)
