# Scenario impedance_slide_high_predictive: impedance_slide_high (same task, wall, seed, weights) with
# the surface's Coulomb friction in the prediction model (issue 13 item 3,
# aphi_control/core/friction_model.py).  Thesis: Fig. 5.8b, 5.9 (extended).  Layout: aphi/experiments/scenario.py.
# With the contact prediction and the impact model (items 1-2) on as well (seed 0): impact 3.2 N,
# 0 losses, slide final error 0.861 m (friction prediction alone: 0.859 m).
# Not here: contact_model.held_force / touch_push (impedance_push_low_predictive.yaml).  Measured
# with them (seed 0): 0 ms out of contact at the touch, but the tool then breaks away on the mu = 1
# wall at 25.6 s and tumbles (5 losses, 54.8 deg; held_force alone 7 losses, 59.4 deg; touch_push
# alone 3 losses, 34.4 deg, 0.122 m), where without them it never breaks away (0.861 m, 0 losses).
# Here: contact_model.impact_onset_distance 0.02 m, as in the other impedance runs (why there):
# seed 0: first contact 11.648 s, impact 7.39 N, 0 ms out of contact after the touch (80 ms
# without it), 0 losses, 7.3 deg, 0.861 m.  Onset 0.01 / 0.015 m: 128 / 20 ms out of contact;
# 0.025 m: tumbles (9 losses); with held_force + touch_push as well: tumbles (seed 0: 10 losses).
# Why the slide tumbles (not the touch options: the held force equals the measured one within
# 0.03 N during the slide, and the run without any of them, today's options, tumbles with seed 1:
# 10 losses, 96 deg; so does this one with seed 1: 4 losses): with the friction prediction the
# NMPC's plans, logged at 25-26.8 s, accelerate the stuck tool to 130-260 mm/s along the wall within
# 0.3 s (the model's friction, the static measured one blended into mu |f_n| v / sqrt(v^2 + eps^2),
# drops below the real 3.9 N as the predicted speed grows), while it moves at 15-40 mm/s; the rotors
# sit at their 0.32 N bound from 23.5 s on (as in the thesis run), and at the break-away (x ~ 0.03 m,
# 26.5 s) the roll runs off (-4 -> -24 deg in 0.8 s).  Without the friction prediction (and with
# held_force, touch_push, onset 0.02 m) seeds 0 / 1 / 2 have 0 losses, 0 / 0 / 8 ms, 5.2 / 2.7 /
# 3.3 N, 0.677 / 0.675 / 0.670 m (the thesis model's 0.677 m), but 18-36 deg in the retract's jerk;
# a tilt bound (interaction_constraints, tilt_max 8 deg) keeps seed 0 at 8.5 deg but seed 1 still
# has 3 losses.  The friction model (friction_model.py) is where the fix belongs.
# Since the extensions' QPs are screened (exact; docs/STEP_TIME.md) the run above (friction
# prediction, onset 0.02 m) tumbles at seed 0 (3 losses, 42.7 deg; onset 0.03 m: 10 losses), and
# the intent friction of hybrid_slide_high_predictive (friction_direction: intent) does not carry
# over: seed 0 12 ms out of contact, seed 1 12 losses, 101 deg.  So this run uses the impedance
# push runs' options (held_force, touch_push 1.0 N, impact_onset_distance 0.03 m) with the friction
# prediction OFF; measured (seeds 0 / 1 / 2): first contact 11.660 / 11.596 / 11.464 s, impact
# 7.42 / 3.53 / 5.85 N, 0 / 0 / 8 ms out of contact after the touch, 0 losses, slide final error
# 0.677 / 0.675 / 0.671 m (the thesis model's 0.677 m: the tool sticks on the mu = 1 wall as in
# the thesis run), but attitude max 32.5 / 31.5 / 7.8 deg: at the retract (32.3 s) the stuck tool
# lets go of the impedance's stored push along the slide and the robot yaws by up to 26 deg while
# it leaves the wall (the thesis run: 7.4 deg).  Held force + onset without touch_push: 0 / 16 /
# 72 ms, 18.9 / 19.0 / 30.3 deg; the onset alone: 28 ms, 8.7 deg (seed 0).
/**:
  ros__parameters:
    scenario:
      name: impedance_slide_high_predictive
      description: "NMPC impedance, push-and-slide on the high-friction wall (mu = 1), contact prediction + impact model (friction prediction off: see the header)"
      thesis_figure: "Fig. 5.8b, 5.9"
      controller: impedance
      task: slide
      wall: high
      frame: surface               # waypoints and forces in F_S of the wall: flies against any surface
      duration: 37.0             # s
      seed: 0
      waypoints:                        # tip in F_S (origin at the surface's point, y_S into it); rest-to-rest quintics between
        times: [0.0, 6.0, 14.0, 17.0, 20.0, 30.0, 32.0, 36.0]
        positions: [0.0, -2.5, 0.0,  0.0, -0.2, 0.0,  0.0, 0.05, 0.0,  0.0, 0.67, 0.0,  0.0, 0.67, 0.0,  1.0, 0.67, 0.0,  1.0, 0.67, 0.0,  1.0, -0.2, 0.0]
        yaws_deg: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      force_steps:                      # f_r in F_S (force on the robot; pushing is f_y < 0)
        times: [0.0]
        forces: [0.0, 0.0, 0.0]
      phases:
        names: [approach, push, slide, retract]
        times: [0.0, 11.0, 20.0, 32.0]
      overrides:
        friction_prediction: false       # the wall's Coulomb friction in the model tumbles this run (header)
        contact_prediction: true          # items 1-2: contact per stage from the predicted position
        impact_model: spring_damper       # the identified wall's collision peak in the predicted force
        contact_model:
          held_force: true                # f_c state without the collision impulse (held_force.py)
          touch_push: 1.0                 # N, least push of the impedance setpoint in contact mode (contact_prediction.py)
          impact_onset_distance: 0.03     # m, the impact row weighs only this close to the face (as the other impedance runs)
