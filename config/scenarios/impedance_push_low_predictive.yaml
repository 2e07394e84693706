# Scenario impedance_push_low_predictive: the thesis run impedance_push_low with the contact prediction and the
# impact model on (issue 13, items 1-2); everything else as there.
# Thesis run: NMPC impedance, push on the low-friction wall (mu = 0.1)
# Thesis: Fig. 5.7a.  Layout: see aphi/experiments/scenario.py.
# Approach: to y = 2.3 m in 6 s, then a quintic to y = 2.55 m at t = 14 s; the tip meets the
# wall face (y = 2.5 m) at about 11.4 s at 0.047 m/s (SPEC section 3: <= 0.05 m/s near contact).
# No force reference: the force comes from pushing the reference into the wall.  After contact
# the desired y goes on to 2.5 + 4/K = 3.17 m by t = 17 s (K = 6 N/m), which gives about -4 N for
# the impedance controller (f = K (p_r,y - p_y)) and about -3 N for the cascaded one (its
# admittance K = 6 N/m moves the reference back).  Same trajectories for both (Section 5.3).
# Measured with the options (seed 0, ground truth): the touch at 8.5 mm/s peaks at 5.7 N, then the
# tool rests 0-40 um before the face with 0 N for 92 ms (the impedance pushes with ~0.2 N there:
# K (p_r,y - p_y) = 6 N/m x 28 mm): the "bounce" is that recoil, not a flight.  contact_model.
# impact_force_allowed 7.0 / 7.5 / 10 / 14 N (6.25 here): first contact 12.088 / 12.060 / 11.976 /
# 11.816 s (thesis 11.384 s), impact 3.5 / 3.0 / 10.5 / 8.7 N, 72 / 72 / 96 / 84 ms out of contact.
# Why it rests there: the collision rebounds the tool at ~1 mm/s, and the filtered F/T force holds
# the impulse for ~20 ms, which the impedance error (+ R_S f_c) yields to; the NMPC then ramps its
# push over one shooting interval (T_st = 0.1 s) towards the impedance's ~0.5 N (K e_p + D e_v).
# Hence two options here (contact_model, both issue 13; the approach is the thesis's):
#   held_force: the f_c state without the collision impulse (held_force.py: its normal push limited
#     to the thrust's);
#   touch_push 1.0 N: in contact mode the setpoint's equilibrium push is at least 1 N where the
#     reference is beyond the face (contact_prediction.touch_push_setpoint; the thesis setpoint once
#     K d > 1 N, about 14.4 s, and in the retract).
# Before impact_onset_distance (below), with these two (seed 0, estimated feedback, ground truth
# metrics): first contact 12.228 s (thesis 11.384 s: +0.84 s, target +0.5 s), impact 6.60 N, 8 ms
# out of contact after the touch, 0 losses, attitude max 1.7 deg, 1 QP failure.  Alone: held_force
# 44 ms (4 QP failures), touch_push 52 ms.
# Tried with both (not kept): impact_force_allowed 10 / 12 / 14 N: first contact 11.968 / 11.892 /
# 11.836 s, impact 6.3 / 5.3 / 6.6 N, but 28 (1.5 N push) / 48 / 44 ms: the faster touch (12 mm/s)
# rebounds at 2 mm/s; touch_push 2.0 N at 12 N: 16 ms, 11.0 N.  switch_lead 0.7 mm (an earlier
# handover to the contact mode, without touch_push): 0 ms but 9.8 N (the push starts before the
# touch).  A force floor (interaction_constraints, 1 / 2 N in contact mode): 12 / 0 ms, but it
# destabilised the rest (2 N: yaw -64 deg and 16 losses in the push; 1 N: 74 deg in the retract).
# The first-contact delay: the impact row prices predicted touches faster than f_allowed / Z =
# 6.25 N / 853 N s/m = 7.3 mm/s; seeing the face within the 1 s horizon the NMPC slows from 10.45 s
# (45 mm before it) and creeps at 7-24 mm/s over the last 10 mm, since lagging costs only the
# impedance error (weight 0.1 on a few tenths of N).
# Why it creeps (the NMPC's plans, logged every 0.1-0.2 s of the approach): every plan ends its
# horizon 1-2 mm before the face at 20-40 mm/s and never crosses it: a stage beyond the face at more
# than 7.3 mm/s costs some 100 (0.1 x the excess^2), one just before it nothing, so the plan keeps
# its last stage at the face, which stays one horizon (1 s) ahead: the tool approaches it as
# d' ~ -d / 1 s.  Hence contact_model.impact_onset_distance 0.02 m (issue 13): the impact row
# weighs only once the measured tool is within 20 mm of the face (or in contact mode), so the
# approach is the thesis's until then; the NMPC brakes over the last 10 mm (55 -> 5 mm/s in 0.3 s).
# Measured with the three (seed 0): first contact 11.580 s (+0.196 s), impact 5.18 N, 0 ms out of
# contact after the touch, 0 losses, attitude max 4.3 deg (a -4 deg roll after the touch), 1 QP
# failure; seeds 1 / 2 / 3 / 4: 11.556 / 11.600 / 11.544 / 11.556 s, 2.70 / 3.26 / 5.81 / 2.86 N,
# 0 / 8 / 4 / 20 ms, 0 losses; node graph (seed 0): 11.588 s, 9.41 N, 0 ms, 0 losses.  Onset 0.01 m:
# 11.476 s but 8.8 N and 28 ms; 0.015 m: 11.564 s, 5.8 N, 0 ms (seed 2: 8.4 N, 40 ms); 0.03 m:
# 11.756 s, 4.9 N, 0 ms.  Tried first (not kept): the impact priced where the tool could not
# brake to 7.3 mm/s before the face at a_b (the switch at d + (v^2 - v_a^2) / (2 a_b)): a_b = 0.25 /
# 0.5 m/s^2: 12.040 / 12.064 s (the plans pin their last stage at that boundary instead); a wider
# switch of the impact alone (width 1 / 2 / 4 mm): 12.516 / 13.100 / 14.476 s (it slows earlier).
# The numbers above are with the IPM's QP solve.  Since the extensions' QPs are screened (HPIPM
# solves a QP without its inequalities first and keeps that exact optimum when it meets them:
# docs/STEP_TIME.md), the touch at 20 mm came off the wall for 56 ms (seed 0; 7.8 N, 11.412 s).
# The touch is a knife edge: the tool hovers 0.2-0.5 mm from the face and a round-off difference
# grows ~10x per 50 ms there (the IPM alone with qp_tol 1e-7 / 1e-8 / 1e-10 gave 4 / 8 / 12 ms on
# impedance_push_high_predictive).  Re-scanned with the screening (seed 0): onset 10 / 15 / 20 /
# 25 / 30 mm: 11.476 s, 8.8 N, 28 ms / 11.564 s, 5.8 N, 0 ms / 11.412 s, 7.8 N, 56 ms / 11.636 s,
# 4.7 N, 0 ms but 21 deg of attitude / 11.660 s, 7.4 N, 0 ms, 1.6 deg; 15 mm seeds 1 / 2: 2.6 N,
# 4 ms / 8.5 N, 40 ms; 30 mm seeds 1 / 2: 11.596 / 11.464 s, 3.5 / 5.9 N, 0 / 8 ms, 0 losses.
# Hence 30 mm: first contact 11.660 s (+0.276 s), impact 7.42 N, 0 ms out of contact after the
# touch, 0 losses, attitude max 1.6 deg, 0 QP failures (push high: the same, 2.4 deg, 3 QP
# failures; slide low: the same, 0.066 m).
/**:
  ros__parameters:
    scenario:
      name: impedance_push_low_predictive
      description: "NMPC impedance, push on the low-friction wall (mu = 0.1), contact prediction + impact model"
      thesis_figure: "Fig. 5.7a"
      controller: impedance
      task: push
      wall: low
      frame: surface               # waypoints and forces in F_S of the wall: flies against any surface
      duration: 29.0             # s
      seed: 0
      waypoints:                        # tip in F_S (origin at the surface's point, y_S into it); rest-to-rest quintics between
        times: [0.0, 6.0, 14.0, 17.0, 24.0, 28.0]
        positions: [0.0, -2.5, 0.0,  0.0, -0.2, 0.0,  0.0, 0.05, 0.0,  0.0, 0.67, 0.0,  0.0, 0.67, 0.0,  0.0, -0.2, 0.0]
        yaws_deg: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      force_steps:                      # f_r in F_S (force on the robot; pushing is f_y < 0)
        times: [0.0]
        forces: [0.0, 0.0, 0.0]
      phases:
        names: [approach, push, retract]
        times: [0.0, 11.0, 24.0]
      overrides:
        contact_prediction: true          # contact per stage from the predicted position (aphi_control/core/contact_prediction.py)
        impact_model: spring_damper       # the identified wall's collision peak in the predicted force
        contact_model:
          held_force: true                # f_c state without the collision impulse (held_force.py)
          touch_push: 1.0                 # N, least push of the impedance setpoint in contact mode (contact_prediction.py)
          impact_onset_distance: 0.03     # m, the impact row weighs only this close to the face (contact_prediction.impact_row_weight)
