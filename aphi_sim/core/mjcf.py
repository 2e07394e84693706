"""MJCF of the FiberThex and its world, generated from the parameters (menagerie conventions).

``robot_xml(robot)`` is the robot file (``fiberthex.xml``): default classes ``visual``,
``collision`` and ``rotor``, a free body ``fiberthex`` whose origin is the composite CoM, a rigidly
attached child body ``ee_tip`` carrying the contact tip and the F/T sensor, named sites (``imu``,
``rotor1..6``, ``ft_sensor``, ``ee``), one motor per rotor site and the sensors.
``scene_xml(robot, world)`` includes it and adds the physics options, floor, wall, lights, the
explicit tip-wall contact pair, two contact sensors (the net tip-wall force, the main-body crash
count) and the ``hover`` keyframe.  ``load_model`` compiles the scene.

Frames and conventions:
- F_B: origin at the CoM of the whole robot (main body + tip), axes the principal axes of J.
- The tip is a sphere of radius r whose centre sits at o_BE - r y_B, so its outermost point along
  +y_B -- where it touches the wall -- is exactly o_BE.  The sites ``ee`` and ``ft_sensor`` and the
  origin of ``ee_tip`` are at o_BE, axes aligned with F_B (F_E = F_B axes).
- Site ``rotor{i}`` sits at o_BAi with its z axis along d_i; its motor has
  gear ``0 0 1 0 0 beta_i c_t``: ctrl is the thrust gamma_i in N, giving the force gamma_i d_i and
  the drag torque beta_i c_t gamma_i d_i (column i of G, Eq. 2.19).  Motors are not ctrl-limited
  (MuJoCo's ctrlrange clamps silently); the simulator enforces the thrust limits and counts them.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from aphi_base.allocation import hover_thrusts, rotor_positions, thrust_axes
from aphi_base.errors import ConfigError
from aphi_base.params import RobotParams, WorldParams

ROBOT_FILE = "fiberthex.xml"
BODY = "fiberthex"
TIP_BODY = "ee_tip"
TIP_GEOM = "tip"
WALL_GEOM = "wall"
FLOOR_GEOM = "floor"
PAIR = "tip_wall"
KEYFRAME = "hover"
CONTACT_SENSOR = "tip_wall_contact"
CRASH_SENSOR = "body_crash"

# Cosmetic / crash geometry (m).  Only the collision shapes matter physically (crash detection).
HUB_RADIUS_M = 0.12
HUB_HALF_HEIGHT_M = 0.03
ARM_RADIUS_M = 0.012
ROTOR_RADIUS_M = 0.12
ROTOR_HALF_HEIGHT_M = 0.004
ROD_RADIUS_M = 0.008
WALL_HALF_THICKNESS_M = 0.05
WALL_HALF_WIDTH_M = 10.0
WALL_HALF_HEIGHT_M = 3.0


def _f(x: float) -> str:
    return f"{float(x):.17g}"


def _v(xs) -> str:
    return " ".join(_f(x) for x in np.ravel(xs))


def _yaw_quat(yaw_rad: float) -> np.ndarray:
    return np.array([math.cos(0.5 * yaw_rad), 0.0, 0.0, math.sin(0.5 * yaw_rad)])


def tip_center_body(robot: RobotParams) -> np.ndarray:
    """Centre of the tip sphere (and the tip's CoM) in F_B (m): o_BE - r y_B."""
    return robot.o_body_ee_array - np.array([0.0, robot.end_effector.tip_radius_m, 0.0])


def main_body_inertial(robot: RobotParams) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass (kg), CoM (3,) in F_B (m) and inertia (3, 3) about that CoM of the main body.

    Chosen so that main body + tip have total mass m, their composite CoM at the origin of F_B and
    the composite inertia about it exactly J (parallel-axis theorem).
    """
    m = robot.mass_kg
    mt = robot.end_effector.tip_mass_kg
    r = robot.end_effector.tip_radius_m
    mb = m - mt
    p_tip = tip_center_body(robot)
    c = -mt * p_tip / mb

    def shift(mass: float, p: np.ndarray) -> np.ndarray:
        return mass * (float(p @ p) * np.eye(3) - np.outer(p, p))

    j_tip = 0.4 * mt * r * r * np.eye(3)
    j_main = robot.inertia_array - j_tip - shift(mt, p_tip) - shift(mb, c)
    eig = np.linalg.eigvalsh(j_main)
    if eig.min() <= 0.0 or 2.0 * eig.max() > eig.sum() * (1.0 + 1e-12):
        raise ConfigError(robot.source, "robot.inertia", list(robot.inertia_kgm2),
                          "an inertia leaving a physical main-body inertia once the tip is removed")
    return mb, c, j_main


def robot_xml(robot: RobotParams) -> str:
    """The FiberThex MJCF (``fiberthex.xml``), generated from ``robot``."""
    mb, c, jm = main_body_inertial(robot)
    mt = robot.end_effector.tip_mass_kg
    r = robot.end_effector.tip_radius_m
    o_be = robot.o_body_ee_array
    p_tip = tip_center_body(robot)
    jt = 0.4 * mt * r * r
    pos = rotor_positions(robot)
    axes = thrust_axes(robot)
    beta = robot.rotors.spin_signs
    ct = robot.rotors.thrust_to_drag_m
    n = robot.rotors.count
    rod_dir = o_be / np.linalg.norm(o_be)
    rod_from = rod_dir * HUB_RADIUS_M
    rod_to = p_tip - rod_dir * r

    arms, rotors, sites, motors = [], [], [], []
    for i in range(n):
        k = i + 1
        arms.append(f'      <geom name="arm{k}" class="collision" type="capsule" size="{_f(ARM_RADIUS_M)}" '
                    f'fromto="0 0 0 {_v(pos[i])}"/>\n'
                    f'      <geom name="arm{k}_visual" class="visual" type="capsule" size="{_f(ARM_RADIUS_M)}" '
                    f'fromto="0 0 0 {_v(pos[i])}" material="frame"/>')
        rotors.append(f'      <geom name="rotor{k}" class="rotor" pos="{_v(pos[i])}" zaxis="{_v(axes[i])}"/>\n'
                      f'      <geom name="rotor{k}_visual" class="visual" type="cylinder" '
                      f'size="{_f(ROTOR_RADIUS_M)} {_f(ROTOR_HALF_HEIGHT_M)}" pos="{_v(pos[i])}" '
                      f'zaxis="{_v(axes[i])}" material="{"prop_ccw" if beta[i] < 0 else "prop_cw"}"/>')
        sites.append(f'      <site name="rotor{k}" pos="{_v(pos[i])}" zaxis="{_v(axes[i])}"/>')
        motors.append(f'    <motor name="thrust{k}" class="fiberthex" site="rotor{k}" '
                      f'gear="0 0 1 0 0 {_f(beta[i] * ct)}"/>')
    nl = "\n"
    return f"""<mujoco model="fiberthex">
  <!-- Generated by aphi_sim.core.mjcf from config/robot.yaml: do not edit. -->
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>

  <default>
    <default class="fiberthex">
      <motor ctrllimited="false"/>
      <site group="5" size="0.005"/>
      <default class="visual">
        <geom group="2" contype="0" conaffinity="0"/>
      </default>
      <default class="collision">
        <geom group="3" type="capsule" contype="1" conaffinity="1"/>
        <default class="rotor">
          <geom type="cylinder" size="{_f(ROTOR_RADIUS_M)} {_f(ROTOR_HALF_HEIGHT_M)}"/>
        </default>
      </default>
    </default>
  </default>

  <asset>
    <material name="frame" rgba="0.15 0.15 0.15 1"/>
    <material name="prop_ccw" rgba="0.2 0.4 0.9 0.6"/>
    <material name="prop_cw" rgba="0.9 0.4 0.2 0.6"/>
    <material name="tip" rgba="0.9 0.8 0.1 1"/>
  </asset>

  <worldbody>
    <body name="{BODY}" childclass="fiberthex">
      <freejoint name="root"/>
      <!-- main body: mass m - m_tip, CoM shifted so that the composite CoM is the body origin,
           inertia chosen so that the composite inertia about the origin is J -->
      <inertial pos="{_v(c)}" mass="{_f(mb)}"
                fullinertia="{_f(jm[0, 0])} {_f(jm[1, 1])} {_f(jm[2, 2])} {_f(jm[0, 1])} {_f(jm[0, 2])} {_f(jm[1, 2])}"/>
      <geom name="hub" class="collision" type="cylinder" size="{_f(HUB_RADIUS_M)} {_f(HUB_HALF_HEIGHT_M)}"/>
      <geom name="hub_visual" class="visual" type="cylinder"
            size="{_f(HUB_RADIUS_M)} {_f(HUB_HALF_HEIGHT_M)}" material="frame"/>
{nl.join(arms)}
{nl.join(rotors)}
      <geom name="rod_visual" class="visual" type="capsule" size="{_f(ROD_RADIUS_M)}"
            fromto="{_v(rod_from)} {_v(rod_to)}" material="frame"/>
      <site name="imu" pos="0 0 0"/>
{nl.join(sites)}
      <camera name="track" pos="0 -3 1" xyaxes="1 0 0 0 0.3 1" mode="track"/>
      <body name="{TIP_BODY}" pos="{_v(o_be)}">
        <inertial pos="{_v(p_tip - o_be)}" mass="{_f(mt)}" diaginertia="{_f(jt)} {_f(jt)} {_f(jt)}"/>
        <geom name="{TIP_GEOM}" type="sphere" size="{_f(r)}" pos="{_v(p_tip - o_be)}"
              contype="0" conaffinity="0" group="2" material="tip"/>
        <site name="ft_sensor" pos="0 0 0"/>
        <site name="ee" pos="0 0 0"/>
      </body>
    </body>
  </worldbody>

  <actuator>
{nl.join(motors)}
  </actuator>

  <sensor>
    <accelerometer name="accelerometer" site="imu"/>
    <gyro name="gyro" site="imu"/>
    <force name="ft_force" site="ft_sensor"/>
    <torque name="ft_torque" site="ft_sensor"/>
    <framepos name="body_pos" objtype="xbody" objname="{BODY}"/>
    <framequat name="body_quat" objtype="xbody" objname="{BODY}"/>
  </sensor>
</mujoco>
"""


def start_body_pose(robot: RobotParams, p_world_ee, yaw_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """Body position (3,) in F_W (m) and quaternion [w, x, y, z] putting the tip at ``p_world_ee``, level."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return np.asarray(p_world_ee, dtype=float) - R @ robot.o_body_ee_array, _yaw_quat(yaw_rad)


def scene_xml(robot: RobotParams, world: WorldParams) -> str:
    """The scene: includes ``fiberthex.xml``, adds options, floor, wall, lights, the pair, the keyframe."""
    cp = world.contact
    mu = world.wall.friction
    y_wall = world.wall_plane_y_m
    p_body, q_body = start_body_pose(robot, world.start_position_m, math.radians(world.start_yaw_deg))
    gamma = hover_thrusts(robot)
    wall_center = [0.0, y_wall + WALL_HALF_THICKNESS_M, WALL_HALF_HEIGHT_M]
    return f"""<mujoco model="fiberthex scene ({world.wall.name} wall, mu = {_f(mu)})">
  <!-- Generated by aphi_sim.core.mjcf from config/world.yaml: do not edit. -->
  <include file="{ROBOT_FILE}"/>

  <option timestep="{_f(cp.timestep_s)}" gravity="0 0 {_f(-robot.gravity_mps2)}" cone="{cp.cone}"
          impratio="{_f(cp.impratio)}" noslip_iterations="{cp.noslip_iterations}"/>

  <statistic center="0 1.25 1.5" extent="3"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="-120" elevation="-20"/>
  </visual>

  <asset>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
             rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
    <material name="wall" rgba="0.7 0.7 0.65 1"/>
  </asset>

  <worldbody>
    <light pos="0 0 6" dir="0 0 -1" directional="true"/>
    <geom name="{FLOOR_GEOM}" size="0 0 0.05" type="plane" material="groundplane"/>
    <body name="wall" pos="{_v(wall_center)}">
      <!-- the face y_W = {_f(y_wall)} m; y_S = +y_W points into the wall -->
      <geom name="{WALL_GEOM}" type="box" material="wall"
            size="{_f(WALL_HALF_WIDTH_M)} {_f(WALL_HALF_THICKNESS_M)} {_f(WALL_HALF_HEIGHT_M)}"/>
    </body>
  </worldbody>

  <contact>
    <pair name="{PAIR}" geom1="{TIP_GEOM}" geom2="{WALL_GEOM}" condim="{cp.condim}"
          friction="{_f(mu)} {_f(mu)} {_f(cp.torsional_friction_m)} {_f(cp.rolling_friction_m)} {_f(cp.rolling_friction_m)}"
          solref="{_v(cp.solref)}" solimp="{_v(cp.solimp)}" solreffriction="{_v(cp.solreffriction)}"/>
  </contact>

  <sensor>
    <!-- ground truth from the contacts themselves: net force ON the tip from the wall, in F_W;
         number of contacts of the main body (hub, arms, rotors) with anything (a crash) -->
    <contact name="{CONTACT_SENSOR}" geom1="{WALL_GEOM}" geom2="{TIP_GEOM}" data="found force" reduce="netforce"/>
    <contact name="{CRASH_SENSOR}" body1="{BODY}" data="found"/>
  </sensor>

  <keyframe>
    <key name="{KEYFRAME}" qpos="{_v(p_body)} {_v(q_body)}" ctrl="{_v(gamma)}"/>
  </keyframe>
</mujoco>
"""


def load_model(robot: RobotParams, world: WorldParams) -> mujoco.MjModel:
    """Compile the scene of ``world`` with the robot of ``robot``."""
    return mujoco.MjModel.from_xml_string(scene_xml(robot, world), assets={ROBOT_FILE: robot_xml(robot).encode()})
