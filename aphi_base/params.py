"""Typed, validated, frozen parameters of the robot, the sensors and the world.

One source of truth: the values are the ``config/*.yaml`` files in the ROS ``ros__parameters``
layout, which the nodes also load with ``--ros-args --params-file``; types, units, bounds and the
cross-field rules are the schema's (``config/schema/``, :mod:`aphi_base.schema`).  Vectors are stored as tuples (hashable,
immutable); the ``*_array`` helpers return fresh numpy copies.
"""
from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from aphi_base.config_reader import load_config
from aphi_base.errors import ConfigError
from aphi_base.schema import section_values
from aphi_base.surface import SurfaceParams, surface_from_values, surface_names


@dataclass(frozen=True)
class RotorParams:
    """Geometry and aerodynamics of the rotors (Table 4.1, SPEC section 2)."""

    count: int
    """Number of rotors n (6 for the hexarotor)."""
    arm_length_m: float
    """Distance from the CoM to each rotor centre (m)."""
    arm_angles_deg: tuple[float, ...]
    """Arm direction psi_i of rotor i in F_B, a_i = [cos psi_i, sin psi_i, 0] (deg)."""
    tilt_deg: float
    """Tilt angle alpha of the thrust axes (deg)."""
    tilt_signs: tuple[int, ...]
    """s_i in {-1, +1}: d_i = cos(s_i alpha) e3 + sin(s_i alpha) (a_i x e3)."""
    spin_signs: tuple[int, ...]
    """beta_i in {-1, +1}: drag torque beta_i c_t gamma_i d_i (Eq. 2.16); -1 counter-clockwise."""
    thrust_coefficient: float
    """c_f (N/Hz^2): thrust gamma = c_f w^2 with w in Hz."""
    drag_coefficient: float
    """c_d (N m/Hz^2): the literal Table 4.1 value; drag torque = c_d w^2 (kept for reference)."""
    thrust_to_drag_m: float
    """c_t (m): drag torque / thrust ratio used in the wrench map G (Eq. 2.15)."""
    thrust_min_n: float
    """Lower thrust bound per rotor (N)."""
    thrust_max_n: float
    """Upper thrust bound per rotor (N)."""

    @property
    def speed_min_hz(self) -> float:
        """Rotor speed at the lower thrust bound (Hz)."""
        return math.sqrt(self.thrust_min_n / self.thrust_coefficient)

    @property
    def speed_max_hz(self) -> float:
        """Rotor speed at the upper thrust bound (Hz)."""
        return math.sqrt(self.thrust_max_n / self.thrust_coefficient)


@dataclass(frozen=True)
class RotorRateParams:
    """Rotor acceleration bounds as functions of the speed w (Hz), SPEC decision.

    dw_max(w) = accel_max_at_zero - accel_max_slope * w / speed_ref   (Hz/s)
    dw_min(w) = -(decel_max_at_zero + decel_max_slope * w / speed_ref) (Hz/s)
    """

    speed_ref_hz: float
    """w_max of the formula (Hz)."""
    accel_max_at_zero: float
    """Acceleration bound at w = 0 (Hz/s)."""
    accel_max_slope: float
    """Decrease of the acceleration bound from w = 0 to w = speed_ref (Hz/s)."""
    decel_max_at_zero: float
    """Deceleration bound magnitude at w = 0 (Hz/s)."""
    decel_max_slope: float
    """Increase of the deceleration bound magnitude from w = 0 to w = speed_ref (Hz/s)."""


@dataclass(frozen=True)
class EscParams:
    """The ESC speed loop (simulation) and the rotorcraft soft start."""

    time_constant_s: float
    """First-order time constant of the speed loop (s)."""
    soft_start_duration_s: float
    """Duration of the rotorcraft start ramp from rest to the minimum speed (s)."""


@dataclass(frozen=True)
class EndEffectorParams:
    """The rigid rod with the F/T sensor and the contact tip."""

    offset_m: tuple[float, float, float]
    """o_BE: tip position in F_B (m)."""
    tip_mass_kg: float
    """Mass of the tip beyond the F/T sensor (kg); included in the robot mass."""
    tip_radius_m: float
    """Radius of the spherical tip geom (m)."""


@dataclass(frozen=True)
class RobotParams:
    """The FiberThex platform (Table 4.1 with the SPEC section 2 decisions)."""

    mass_kg: float
    """Total mass m (kg)."""
    inertia_kgm2: tuple[float, ...]
    """Inertia J about the CoM in F_B, row-major 3x3 (kg m^2); symmetric positive definite."""
    gravity_mps2: float
    """Gravitational acceleration g (m/s^2); gravity acts along -z_W."""
    rotors: RotorParams
    """Rotor geometry and aerodynamics."""
    rotor_rate: RotorRateParams
    """Rotor acceleration bounds."""
    esc: EscParams
    """ESC model."""
    end_effector: EndEffectorParams
    """End-effector geometry."""
    source: str = field(default="<dict>", compare=False)
    """File the parameters were read from (for error messages)."""

    @property
    def inertia_array(self) -> np.ndarray:
        """J as a (3, 3) array in F_B (kg m^2)."""
        return np.array(self.inertia_kgm2, dtype=float).reshape(3, 3)

    @property
    def o_body_ee_array(self) -> np.ndarray:
        """o_BE as a (3,) array in F_B (m)."""
        return np.array(self.end_effector.offset_m, dtype=float)

    @property
    def hover_thrust_total_n(self) -> float:
        """m g (N)."""
        return self.mass_kg * self.gravity_mps2


@dataclass(frozen=True)
class MocapParams:
    """Simulated motion capture."""

    rate_hz: float
    """Sample rate (Hz)."""
    position_noise_m: float
    """Position noise standard deviation (m)."""
    attitude_noise_deg: float
    """Attitude noise standard deviation per axis (deg)."""
    latency_s: float
    """Delay of each sample (s); 0 for none."""


@dataclass(frozen=True)
class ImuParams:
    """Simulated IMU at the CoM."""

    rate_hz: float
    """Sample rate (Hz)."""
    accel_noise_mps2: float
    """Specific-force noise standard deviation (m/s^2)."""
    gyro_noise_radps: float
    """Angular-rate noise standard deviation (rad/s)."""


@dataclass(frozen=True)
class FtParams:
    """Simulated force/torque sensor at the end-effector tip, frame F_E."""

    rate_hz: float
    """Sample rate (Hz)."""
    force_noise_n: float
    """Force noise standard deviation (N)."""
    torque_noise_nm: float
    """Torque noise standard deviation (N m)."""


@dataclass(frozen=True)
class SensorParams:
    """All simulated sensors (SPEC section 5 defaults)."""

    mocap: MocapParams
    """Motion capture."""
    imu: ImuParams
    """IMU."""
    ft: FtParams
    """Force/torque sensor."""

    def noiseless(self) -> "SensorParams":
        """The same sensors with every noise set to zero (for exact tests)."""
        return SensorParams(
            mocap=MocapParams(self.mocap.rate_hz, 0.0, 0.0, self.mocap.latency_s),
            imu=ImuParams(self.imu.rate_hz, 0.0, 0.0),
            ft=FtParams(self.ft.rate_hz, 0.0, 0.0),
        )


@dataclass(frozen=True)
class ContactParams:
    """MuJoCo contact settings of the tip-wall pair (SPEC section 3)."""

    timestep_s: float
    """Physics step (s)."""
    cone: str
    """Friction cone: 'elliptic' (the pyramidal cone chatters)."""
    impratio: float
    """Ratio of frictional to normal constraint impedance."""
    noslip_iterations: int
    """Noslip solver iterations (removes friction creep)."""
    condim: int
    """Contact dimensionality of the pair (3: normal + tangential friction)."""
    torsional_friction_m: float
    """Torsional friction coefficient of the pair (m)."""
    rolling_friction_m: float
    """Rolling friction coefficient of the pair (m)."""
    solref: tuple[float, float]
    """Normal solver reference: (time constant s, damping ratio)."""
    solimp: tuple[float, float, float, float, float]
    """Solver impedance (dmin, dmax, width m, midpoint, power)."""
    solreffriction: tuple[float, float]
    """Frictional solver reference of the pair."""


@dataclass(frozen=True)
class WorldParams:
    """Start pose, the surfaces (the selected one: ``wall``) and the contact model."""

    wall: SurfaceParams
    """The surface of this run (``world.wall``)."""
    walls: tuple[SurfaceParams, ...]
    """Every surface of world.surfaces, in file order."""
    start_position_m: tuple[float, float, float]
    """End-effector position at t = 0 in F_W (m)."""
    start_yaw_deg: float
    """Yaw at t = 0 (deg)."""
    contact: ContactParams
    """Contact settings."""

    @property
    def surface(self) -> SurfaceParams:
        """The surface of this run (= ``wall``)."""
        return self.wall

    def with_wall(self, name: str) -> "WorldParams":
        """The same world with another surface; ConfigError if ``name`` is unknown."""
        for w in self.walls:
            if w.name == name:
                return dataclasses.replace(self, wall=w)
        raise ConfigError("world", "world.wall", name, f"one of {sorted(w.name for w in self.walls)}")

    def with_start(self, p_world_ee, yaw_deg: float) -> "WorldParams":
        """The same world starting with the tip at ``p_world_ee`` (3, F_W, m) and yaw ``yaw_deg``."""
        return dataclasses.replace(self, start_position_m=tuple(float(x) for x in p_world_ee),
                                   start_yaw_deg=float(yaw_deg))


# --------------------------------------------------------------------------- readers
# Types, bounds and the cross-field rules are the schema's (config/schema/, aphi_base.schema).


def robot_from_params(params: Mapping, source: str = "<dict>") -> RobotParams:
    """Build :class:`RobotParams` from a ``ros__parameters`` mapping holding ``robot``."""
    v = section_values(params, "robot", source)
    rotors = RotorParams(
        count=v["robot.rotors.count"],
        arm_length_m=v["robot.rotors.arm_length"],
        arm_angles_deg=tuple(v["robot.rotors.arm_angles_deg"]),
        tilt_deg=v["robot.rotors.tilt_deg"],
        tilt_signs=tuple(v["robot.rotors.tilt_signs"]),
        spin_signs=tuple(v["robot.rotors.spin_signs"]),
        thrust_coefficient=v["robot.rotors.thrust_coefficient"],
        drag_coefficient=v["robot.rotors.drag_coefficient"],
        thrust_to_drag_m=v["robot.rotors.thrust_to_drag"],
        thrust_min_n=v["robot.rotors.thrust_min"],
        thrust_max_n=v["robot.rotors.thrust_max"],
    )
    rate = RotorRateParams(
        speed_ref_hz=v["robot.rotor_rate.speed_ref"],
        accel_max_at_zero=v["robot.rotor_rate.accel_max_at_zero"],
        accel_max_slope=v["robot.rotor_rate.accel_max_slope"],
        decel_max_at_zero=v["robot.rotor_rate.decel_max_at_zero"],
        decel_max_slope=v["robot.rotor_rate.decel_max_slope"],
    )
    esc = EscParams(
        time_constant_s=v["robot.esc.time_constant"],
        soft_start_duration_s=v["robot.esc.soft_start_duration"],
    )
    end_effector = EndEffectorParams(
        offset_m=tuple(v["robot.end_effector.offset"]),  # type: ignore[arg-type]
        tip_mass_kg=v["robot.end_effector.tip_mass"],
        tip_radius_m=v["robot.end_effector.tip_radius"],
    )
    return RobotParams(
        mass_kg=v["robot.mass"],
        inertia_kgm2=tuple(v["robot.inertia"]),
        gravity_mps2=v["robot.gravity"],
        rotors=rotors,
        rotor_rate=rate,
        esc=esc,
        end_effector=end_effector,
        source=source,
    )


def sensors_from_params(params: Mapping, source: str = "<dict>") -> SensorParams:
    """Build :class:`SensorParams` from a mapping holding ``sensors``."""
    v = section_values(params, "sensors", source)
    return SensorParams(
        mocap=MocapParams(
            rate_hz=v["sensors.mocap.rate"],
            position_noise_m=v["sensors.mocap.position_noise"],
            attitude_noise_deg=v["sensors.mocap.attitude_noise_deg"],
            latency_s=v["sensors.mocap.latency"],
        ),
        imu=ImuParams(
            rate_hz=v["sensors.imu.rate"],
            accel_noise_mps2=v["sensors.imu.accel_noise"],
            gyro_noise_radps=v["sensors.imu.gyro_noise"],
        ),
        ft=FtParams(
            rate_hz=v["sensors.ft.rate"],
            force_noise_n=v["sensors.ft.force_noise"],
            torque_noise_nm=v["sensors.ft.torque_noise"],
        ),
    )


def world_from_params(params: Mapping, source: str = "<dict>") -> WorldParams:
    """Build :class:`WorldParams` from a mapping holding ``world`` and ``contact``."""
    v = section_values(params, ("world", "contact"), source)
    walls = tuple(surface_from_values(n, v, source) for n in surface_names(v))
    by_name = {x.name: x for x in walls}
    if v["world.wall"] not in by_name:
        raise ConfigError(source, "world.wall", v["world.wall"], f"a key of world.surfaces {sorted(by_name)}")
    contact = ContactParams(
        timestep_s=v["contact.timestep"],
        cone=v["contact.cone"],
        impratio=v["contact.impratio"],
        noslip_iterations=v["contact.noslip_iterations"],
        condim=v["contact.condim"],
        torsional_friction_m=v["contact.torsional_friction"],
        rolling_friction_m=v["contact.rolling_friction"],
        solref=tuple(v["contact.solref"]),  # type: ignore[arg-type]
        solimp=tuple(v["contact.solimp"]),  # type: ignore[arg-type]
        solreffriction=tuple(v["contact.solreffriction"]),  # type: ignore[arg-type]
    )
    return WorldParams(
        wall=by_name[v["world.wall"]],
        walls=walls,
        start_position_m=tuple(v["world.start_position"]),  # type: ignore[arg-type]
        start_yaw_deg=v["world.start_yaw_deg"],
        contact=contact,
    )


def surface_from_params(params: Mapping, source: str = "<dict>") -> SurfaceParams:
    """The surface of this run (``world.wall``) from a mapping holding ``world.wall`` and
    ``world.surfaces`` (what the controller-side nodes read: R_S, the normal)."""
    v = section_values(params, ("world.wall", "world.default_extent", "world.surfaces"), source)
    names = surface_names(v)
    if v["world.wall"] not in names:
        raise ConfigError(source, "world.wall", v["world.wall"], f"a key of world.surfaces {sorted(names)}")
    return surface_from_values(v["world.wall"], v, source)


# --------------------------------------------------------------------------- file loaders


def load_robot(path: str | os.PathLike | None = None) -> RobotParams:
    """Load ``config/robot.yaml`` (or ``path``); ConfigError on any bad value."""
    return load_config(robot_from_params, "robot.yaml", path)


def load_sensors(path: str | os.PathLike | None = None) -> SensorParams:
    """Load ``config/sensors.yaml`` (or ``path``)."""
    return load_config(sensors_from_params, "sensors.yaml", path)


def load_world(path: str | os.PathLike | None = None, wall: str | None = None) -> WorldParams:
    """Load ``config/world.yaml`` (or ``path``), optionally selecting another wall variant."""
    return load_config(_world_with_wall, "world.yaml", path, wall=wall)


def _world_with_wall(params: Mapping, source: str, wall: str | None) -> WorldParams:
    world = world_from_params(params, source)
    if wall is not None:
        try:
            world = world.with_wall(wall)
        except ConfigError:
            raise ConfigError(source, "world.wall", wall, f"one of {sorted(w.name for w in world.walls)}") from None
    return world
