"""The simulated robot against the controller's model, and the external forces on it (no rclpy).

``plant`` (config/schema/plant.yaml; a scenario's ``plant:`` block over config/world.yaml) changes
only what is simulated: :func:`plant_robot` gives the RobotParams the simulator (and the
rotorcraft's ESC) run with, the controllers keep the model's.  With every value at its identity
the model's RobotParams object itself is returned (nothing changes, bit for bit).

``disturbances`` (config/schema/disturbances.yaml): forces on the body at its CoM, in F_W, as
parallel lists.  :class:`Disturbances` gives the force at time t:

- ``step``: forces_N on [start, start + duration);
- ``gust``: forces_N (1 - cos(2 pi (t - start) / duration)) / 2 on the same window (peak at mid);
- ``turbulence``: per axis, a first-order low-pass of white noise (time constant
  ``turbulence_time_constant_s``) with stationary standard deviation forces_N, from its own
  generator seeded with the run's seed (the sensor noise stream is untouched), on the window.

The simulator applies the sum (``xfrc_applied`` of the body) and reports it as ground truth only.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from aphi_base.params import RobotParams
from aphi_base.schema import section_values

TURBULENCE_SEED_OFFSET = 7919
"""Added to the run's seed for the turbulence generator (a stream of its own)."""


@dataclass(frozen=True)
class PlantParams:
    """Departures of the simulated robot from the model (identity: 1, 1, 0, 1, 1, 0)."""

    mass_scale: float
    inertia_scale: float
    com_offset_m: tuple[float, float, float]
    """Offset of the simulated CoM in F_B (m)."""
    thrust_coefficient_scale: float
    drag_coefficient_scale: float
    esc_time_constant_s: float
    """The simulated ESC's time constant (s); 0: the model's."""

    @property
    def is_identity(self) -> bool:
        return (self.mass_scale == 1.0 and self.inertia_scale == 1.0 and self.com_offset_m == (0.0, 0.0, 0.0)
                and self.thrust_coefficient_scale == 1.0 and self.drag_coefficient_scale == 1.0
                and self.esc_time_constant_s == 0.0)


@dataclass(frozen=True)
class DisturbanceParams:
    """The external forces: parallel tuples, one entry per disturbance."""

    kinds: tuple[str, ...]
    start_s: tuple[float, ...]
    duration_s: tuple[float, ...]
    forces_N: tuple[tuple[float, float, float], ...]
    """F_W (N) per disturbance (turbulence: per-axis standard deviation)."""
    turbulence_time_constant_s: float

    @property
    def empty(self) -> bool:
        return not self.kinds


def plant_from_params(params: Mapping, source: str = "<dict>") -> PlantParams:
    """:class:`PlantParams` from a mapping holding ``plant``."""
    v = section_values(params, "plant", source)
    q = "plant."
    return PlantParams(mass_scale=v[q + "mass_scale"], inertia_scale=v[q + "inertia_scale"],
                       com_offset_m=tuple(float(x) for x in v[q + "com_offset_m"]),  # type: ignore[arg-type]
                       thrust_coefficient_scale=v[q + "thrust_coefficient_scale"],
                       drag_coefficient_scale=v[q + "drag_coefficient_scale"],
                       esc_time_constant_s=v[q + "esc_time_constant_s"])


def disturbances_from_params(params: Mapping, source: str = "<dict>") -> DisturbanceParams:
    """:class:`DisturbanceParams` from a mapping holding ``disturbances``."""
    v = section_values(params, "disturbances", source)
    q = "disturbances."
    f = v[q + "forces_N"]
    return DisturbanceParams(kinds=tuple(v[q + "kinds"]), start_s=tuple(v[q + "start_s"]),
                             duration_s=tuple(v[q + "duration_s"]),
                             forces_N=tuple(tuple(float(x) for x in f[3 * i:3 * i + 3]) for i in range(len(f) // 3)),
                             turbulence_time_constant_s=v[q + "turbulence_time_constant_s"])


def plant_robot(robot: RobotParams, plant: PlantParams) -> RobotParams:
    """The RobotParams of the simulated robot (``robot`` itself when ``plant`` is the identity).

    Mass and inertia scaled; the thrust coefficient c_f scaled (gamma = s_f c_f w^2); the drag
    torque per thrust c_t = c_d / c_f scaled by s_d / s_f; the ESC time constant replaced.  The
    CoM offset is the simulator's (:func:`aphi_sim.core.mjcf.robot_xml`)."""
    if plant.is_identity:
        return robot
    r = robot.rotors
    rotors = dataclasses.replace(
        r, thrust_coefficient=r.thrust_coefficient * plant.thrust_coefficient_scale,
        drag_coefficient=r.drag_coefficient * plant.drag_coefficient_scale,
        thrust_to_drag_m=r.thrust_to_drag_m * plant.drag_coefficient_scale / plant.thrust_coefficient_scale)
    esc = robot.esc if plant.esc_time_constant_s == 0.0 else dataclasses.replace(
        robot.esc, time_constant_s=plant.esc_time_constant_s)
    return dataclasses.replace(robot, mass_kg=robot.mass_kg * plant.mass_scale,
                               inertia_kgm2=tuple(x * plant.inertia_scale for x in robot.inertia_kgm2),
                               rotors=rotors, esc=esc)


class Disturbances:
    """The external force on the body (N, F_W) at each physics step: :meth:`force` (t)."""

    def __init__(self, params: DisturbanceParams, dt: float, seed: int) -> None:
        self.params = params
        self.dt = float(dt)
        self._rng = np.random.default_rng(int(seed) + TURBULENCE_SEED_OFFSET)
        self._state = [np.zeros(3) for _ in params.kinds]
        self._a = math.exp(-self.dt / params.turbulence_time_constant_s)
        self._b = math.sqrt(1.0 - self._a * self._a)

    def force(self, t: float) -> np.ndarray:
        """Sum of the active disturbances at ``t`` (s) (3,) N, F_W; advances the turbulence state
        (call once per physics step, in time order)."""
        p = self.params
        out = np.zeros(3)
        for i, kind in enumerate(p.kinds):
            f = np.asarray(p.forces_N[i], dtype=float)
            if kind == "turbulence":  # the noise runs from t = 0 so the window starts at steady state
                self._state[i] = self._a * self._state[i] + self._b * self._rng.standard_normal(3)
            t0, d = p.start_s[i], p.duration_s[i]
            if not t0 <= t < t0 + d:
                continue
            if kind == "step":
                out += f
            elif kind == "gust":
                out += f * (0.5 * (1.0 - math.cos(2.0 * math.pi * (t - t0) / d)))
            else:
                out += f * self._state[i]
        return out
