"""``aphi identify-wall [--wall NAME] [--json FILE]``: the simulated wall as a spring-damper (issue 13).

Pushes the simulated tool into the MuJoCo wall (aphi_sim/core/wall_identification.py) and prints
the fitted k (N/m) and d (N s/m), the fit's RMS residual, the collision peak of each impact against
the impact model's Z v (Z from k, d and the tool's effective mass), and the contact settings the
numbers belong to.  config/controllers.yaml ``nmpc.contact_model.stiffness`` / ``damping`` are its output.
"""
from __future__ import annotations

import argparse
import json

import numpy as np


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="aphi identify-wall", description=__doc__.splitlines()[0])
    p.add_argument("--wall", default=None, help="surface of config/world.yaml (default: world.wall)")
    p.add_argument("--json", default=None, help="also write the numbers to this file")
    args = p.parse_args(argv)
    from aphi_base.params import load_robot, load_world
    from aphi_control.core.contact_prediction import effective_mass_kg, impact_force_per_velocity
    from aphi_sim.core.wall_identification import identify_wall

    robot, world = load_robot(), load_world(wall=args.wall)
    fit = identify_wall(robot, world)
    cp = world.contact
    solref = world.wall.contact_value("solref", cp.solref)
    solimp = world.wall.contact_value("solimp", cp.solimp)
    m_eff = effective_mass_kg(robot.mass_kg, robot.inertia_array, robot.o_body_ee_array, np.array([0.0, 1.0, 0.0]))
    z = impact_force_per_velocity(fit.stiffness_npm, fit.damping_nspm, m_eff)
    print(f"wall {world.wall.name}: solref {list(solref)}, solimp {list(solimp)}, timestep {cp.timestep_s} s")
    print(f"  k = {fit.stiffness_npm:.1f} N/m, d = {fit.damping_nspm:.2f} N s/m "
          f"(least squares over {fit.samples} samples in contact, RMS residual {fit.rms_residual_n:.2f} N)")
    print(f"  effective mass along y_S {m_eff:.3f} kg, impact model Z = {z:.1f} N s/m")
    for v, peak in fit.impact_peaks:
        print(f"  impact at {v:.3f} m/s: peak {peak:6.2f} N (Z v = {z * v:6.2f} N)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"wall": world.wall.name, "stiffness_npm": fit.stiffness_npm, "damping_nspm": fit.damping_nspm,
                       "rms_residual_n": fit.rms_residual_n, "samples": fit.samples, "impact_z_nspm": z,
                       "impact_peaks": fit.impact_peaks, "solref": list(solref), "solimp": list(solimp)}, fh, indent=2)
    return 0
