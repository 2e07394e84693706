# Schema of the real-time settings of every node's process (values: config/nodes.yaml); used in
# sim.mode realtime only (aphi_ros/rt_setup.py; what a machine needs: README, "Real-time mode").
realtime:
  priority:
    type: integer
    unit: "1"
    description: SCHED_FIFO priority of the node's process (all its threads) in realtime mode, as ros2_control's controller manager sets its thread; 0 = the default scheduler. Not permitted (no CAP_SYS_NICE, rtprio limit too low) -> a warning saying how to allow it, and the node runs on the default scheduler. Ignored in lockstep.
    validation: {ge: 0, le: 98}
  cpu_affinity:
    type: integer_array
    unit: "-"
    description: CPUs (0-based) the node's process may run on in realtime mode; empty = every CPU. A CPU this machine does not offer the process is an error.
    validation: {custom: [cpu_list]}
  lock_memory:
    type: bool
    unit: "-"
    description: Lock the process's memory (mlockall, current and future pages) in realtime mode so no page fault waits for the disk; not permitted (RLIMIT_MEMLOCK) -> a warning, and the node runs unlocked. Ignored in lockstep.
  freeze_gc:
    type: bool
    unit: "-"
    description: In realtime mode, after the node is built, one full garbage collection and then gc.freeze(), so the collector's later full passes skip every object of the start-up (a full pass over them took 12-24 ms per node, a burst of deadline misses). Ignored in lockstep.
