"""Typed, validated, frozen parameters of the robot, the sensors and the world.

One source of truth: the ``config/*.yaml`` files in the ROS ``ros__parameters`` layout, which the
nodes also load with ``--ros-args --params-file``.  Vectors are stored as tuples (hashable,
immutable); the ``*_array`` helpers return fresh numpy copies.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from aphi_base.config_reader import Reader, config_dir, load_ros_parameters
from aphi_base.errors import ConfigError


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
class WallParams:
    """One wall variant."""

    name: str
    """Variant name ('low', 'high')."""
    friction: float
    """Coulomb friction coefficient mu of the tip-wall contact."""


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
    """Start pose, the selected wall and the contact model."""

    wall: WallParams
    """The wall of this run."""
    walls: tuple[WallParams, ...]
    """Every wall variant defined."""
    wall_plane_y_m: float
    """The wall face is the plane y_W = wall_plane_y_m (m); y_S = +y_W points into it."""
    start_position_m: tuple[float, float, float]
    """End-effector position at t = 0 in F_W (m)."""
    start_yaw_deg: float
    """Yaw at t = 0 (deg)."""
    contact: ContactParams
    """Contact settings."""

    def with_wall(self, name: str) -> "WorldParams":
        """The same world with another wall variant; ConfigError if ``name`` is unknown."""
        for w in self.walls:
            if w.name == name:
                return WorldParams(w, self.walls, self.wall_plane_y_m, self.start_position_m,
                                   self.start_yaw_deg, self.contact)
        raise ConfigError("world", "world.wall", name, f"one of {sorted(w.name for w in self.walls)}")


# --------------------------------------------------------------------------- readers


def robot_from_params(params: Mapping, source: str = "<dict>") -> RobotParams:
    """Build :class:`RobotParams` from a ``ros__parameters`` mapping holding ``robot``."""
    r = Reader(params, source).section("robot")
    mass = r.number("mass", positive=True)
    inertia = r.vector("inertia", 9)
    J = np.array(inertia).reshape(3, 3)
    if not np.allclose(J, J.T, atol=1e-12):
        raise r.error("inertia", list(inertia), "a symmetric 3x3 matrix (row-major, 9 numbers)")
    if np.min(np.linalg.eigvalsh(J)) <= 0.0:
        raise r.error("inertia", list(inertia), "a positive definite matrix (all eigenvalues > 0)")
    gravity = r.number("gravity", positive=True)

    rr = r.section("rotors")
    count = rr.integer("count", lo=1, hi=16)
    tmin = rr.number("thrust_min", nonnegative=True)
    tmax = rr.number("thrust_max", positive=True)
    if not tmin < tmax:
        raise rr.error("thrust_max", tmax, f"a number > thrust_min = {tmin} (limits reversed)")
    rotors = RotorParams(
        count=count,
        arm_length_m=rr.number("arm_length", positive=True),
        arm_angles_deg=rr.vector("arm_angles_deg", count),
        tilt_deg=rr.number("tilt_deg", lo=-89.0, hi=89.0),
        tilt_signs=_signs(rr, "tilt_signs", count),
        spin_signs=_signs(rr, "spin_signs", count),
        thrust_coefficient=rr.number("thrust_coefficient", positive=True),
        drag_coefficient=rr.number("drag_coefficient", positive=True),
        thrust_to_drag_m=rr.number("thrust_to_drag", positive=True),
        thrust_min_n=tmin,
        thrust_max_n=tmax,
    )
    if count != 6:
        raise rr.error("count", count, "6 (the model library covers the fixed-tilt hexarotor)")

    q = r.section("rotor_rate")
    rate = RotorRateParams(
        speed_ref_hz=q.number("speed_ref", positive=True),
        accel_max_at_zero=q.number("accel_max_at_zero", positive=True),
        accel_max_slope=q.number("accel_max_slope"),
        decel_max_at_zero=q.number("decel_max_at_zero", positive=True),
        decel_max_slope=q.number("decel_max_slope"),
    )
    if rate.accel_max_at_zero - rate.accel_max_slope * rotors.speed_max_hz / rate.speed_ref_hz <= 0.0:
        raise q.error("accel_max_slope", rate.accel_max_slope,
                      "a slope leaving a positive acceleration bound at the maximum speed")
    if rate.decel_max_at_zero + rate.decel_max_slope * rotors.speed_min_hz / rate.speed_ref_hz <= 0.0:
        raise q.error("decel_max_slope", rate.decel_max_slope,
                      "a slope leaving a positive deceleration bound at the minimum speed")

    e = r.section("esc")
    esc = EscParams(
        time_constant_s=e.number("time_constant", positive=True),
        soft_start_duration_s=e.number("soft_start_duration", positive=True),
    )
    ee = r.section("end_effector")
    end_effector = EndEffectorParams(
        offset_m=ee.vector("offset", 3),  # type: ignore[arg-type]
        tip_mass_kg=ee.number("tip_mass", positive=True),
        tip_radius_m=ee.number("tip_radius", positive=True),
    )
    if end_effector.tip_mass_kg >= 0.1 * mass:
        raise ee.error("tip_mass", end_effector.tip_mass_kg, f"a mass < 10 % of robot.mass = {mass}")
    return RobotParams(
        mass_kg=mass,
        inertia_kgm2=inertia,
        gravity_mps2=gravity,
        rotors=rotors,
        rotor_rate=rate,
        esc=esc,
        end_effector=end_effector,
        source=source,
    )


def sensors_from_params(params: Mapping, source: str = "<dict>") -> SensorParams:
    """Build :class:`SensorParams` from a mapping holding ``sensors``."""
    s = Reader(params, source).section("sensors")
    m = s.section("mocap")
    i = s.section("imu")
    f = s.section("ft")
    return SensorParams(
        mocap=MocapParams(
            rate_hz=m.number("rate", positive=True, hi=1000.0),
            position_noise_m=m.number("position_noise", nonnegative=True),
            attitude_noise_deg=m.number("attitude_noise_deg", nonnegative=True),
            latency_s=m.number("latency", nonnegative=True, hi=0.5),
        ),
        imu=ImuParams(
            rate_hz=i.number("rate", positive=True, hi=1000.0),
            accel_noise_mps2=i.number("accel_noise", nonnegative=True),
            gyro_noise_radps=i.number("gyro_noise", nonnegative=True),
        ),
        ft=FtParams(
            rate_hz=f.number("rate", positive=True, hi=1000.0),
            force_noise_n=f.number("force_noise", nonnegative=True),
            torque_noise_nm=f.number("torque_noise", nonnegative=True),
        ),
    )


def world_from_params(params: Mapping, source: str = "<dict>") -> WorldParams:
    """Build :class:`WorldParams` from a mapping holding ``world`` and ``contact``."""
    root = Reader(params, source)
    w = root.section("world")
    ws = w.section("walls")
    walls = []
    for name in ws.keys():
        walls.append(WallParams(name=name, friction=ws.section(name).number("friction", nonnegative=True, hi=10.0)))
    if not walls:
        raise w.error("walls", {}, "at least one wall variant")
    selected = w.string("wall")
    by_name = {x.name: x for x in walls}
    if selected not in by_name:
        raise w.error("wall", selected, f"one of the defined walls {sorted(by_name)}")
    c = root.section("contact")
    contact = ContactParams(
        timestep_s=c.number("timestep", positive=True, hi=0.01),
        cone=c.string("cone", choices=("elliptic", "pyramidal")),
        impratio=c.number("impratio", positive=True),
        noslip_iterations=c.integer("noslip_iterations", lo=0, hi=1000),
        condim=c.integer("condim", lo=1, hi=6),
        torsional_friction_m=c.number("torsional_friction", nonnegative=True),
        rolling_friction_m=c.number("rolling_friction", nonnegative=True),
        solref=c.vector("solref", 2),  # type: ignore[arg-type]
        solimp=c.vector("solimp", 5),  # type: ignore[arg-type]
        solreffriction=c.vector("solreffriction", 2),  # type: ignore[arg-type]
    )
    if contact.condim not in (1, 3, 4, 6):
        raise c.error("condim", contact.condim, "one of 1, 3, 4, 6")
    return WorldParams(
        wall=by_name[selected],
        walls=tuple(walls),
        wall_plane_y_m=w.number("wall_plane_y"),
        start_position_m=w.vector("start_position", 3),  # type: ignore[arg-type]
        start_yaw_deg=w.number("start_yaw_deg", lo=-180.0, hi=180.0),
        contact=contact,
    )


def _signs(r: Reader, name: str, count: int) -> tuple[int, ...]:
    values = r.vector(name, count)
    for k, v in enumerate(values):
        if v not in (-1.0, 1.0):
            raise r.error(f"{name}[{k}]", v, "-1 or +1")
    return tuple(int(v) for v in values)


# --------------------------------------------------------------------------- file loaders


def _path(path: str | os.PathLike | None, default_name: str) -> Path:
    return Path(path) if path is not None else config_dir() / default_name


def load_robot(path: str | os.PathLike | None = None) -> RobotParams:
    """Load ``config/robot.yaml`` (or ``path``); ConfigError on any bad value."""
    p = _path(path, "robot.yaml")
    return robot_from_params(load_ros_parameters(p), str(p))


def load_sensors(path: str | os.PathLike | None = None) -> SensorParams:
    """Load ``config/sensors.yaml`` (or ``path``)."""
    p = _path(path, "sensors.yaml")
    return sensors_from_params(load_ros_parameters(p), str(p))


def load_world(path: str | os.PathLike | None = None, wall: str | None = None) -> WorldParams:
    """Load ``config/world.yaml`` (or ``path``), optionally selecting another wall variant."""
    p = _path(path, "world.yaml")
    world = world_from_params(load_ros_parameters(p), str(p))
    if wall is not None:
        try:
            world = world.with_wall(wall)
        except ConfigError:
            raise ConfigError(str(p), "world.wall", wall, f"one of {sorted(w.name for w in world.walls)}") from None
    return world
