# The rotorcraft (rotorcraft-genom3 + the simulated ESCs): input watchdog, rate watchdogs, and
# the rotorcraft node's lockstep waits and fault injection.  The rule is
# aphi_control/core/rotorcraft.py; the node is aphi_control/nodes/rotorcraft_node.py.
/**:
  ros__parameters:
    rotorcraft:
      start_armed: true                 # start running at the hover speeds (the simulation starts in hover)
      watchdog_timeout: 0.5             # s (simulated): an older command trips the input watchdog
      ramp_down_duration: 1.0           # s: watchdog ramp from the last command to w_min, then disarm
      rate_window: 0.1                  # s (simulated): sliding window of the IMU and command rate watchdogs
      rate_min_fraction: 0.8            # a measured rate below this fraction of nominal is an ERROR
      command_timeout: 2.0              # wall s to wait for the command of an open period (then hold)
      first_command_timeout: 20.0       # wall s to wait for the very first command (controller start-up)
      diagnostics_every: 25             # periods
      faults: []                        # rotor_loss@T[:DURATION] (aphi_faults); empty = none
      fault_rotor: 0                    # 0-based rotor of rotor_loss
      fault_rotor_mode: "off"           # off (speed 0) | stuck (speed held)
