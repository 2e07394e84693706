"""aphi_faults: fault injection, one package for the graph and the in-process loop (pure, no rclpy).

A spec names the fault, its start time T (s, simulation time) and optionally its duration (s)::

    mocap_dropout@22:0.5   ft_spike@22   rotor_loss@22   qp_fail@22:0.02

The fault acts on the samples (or steps) with time in [T, T + DURATION).  DURATION = 0 (the
default of the sample faults) means one shot: the first affected sample at or after T.  Defaults
when DURATION is omitted: :data:`DEFAULT_DURATIONS_S` (inf = until the end of the run).

=============  ====================================================================
name           what it does
=============  ====================================================================
mocap_dropout  motion-capture samples are not delivered
mocap_jump     motion-capture position offset by ``mocap_jump_m`` (0.5 m along +y_W)
imu_nan        IMU specific force and angular rate are NaN
ft_spike       F/T force offset by ``ft_spike_n`` (200 N along -y_E)
ft_nan         F/T force and torque are NaN
qp_fail        the NMPC's QP result counts as failed (``fail_next_qp`` hook)
command_stall  the command stream stops: the rotorcraft keeps the last command it received
rotor_loss     one rotor (``rotor_index``, 0-based) stops (``off``) or is ``stuck``
node_kill      graph only: the launcher SIGKILLs a node (default maneuver) at T
=============  ====================================================================

Modules: :mod:`.spec` (names, defaults, the parser), :mod:`.routing` (the one table: which node
injects which fault through which parameter, at which stage, and which detectors must see it),
:mod:`.windows` (when a fault acts), :mod:`.injectors` (one injector per stage).
"""
from aphi_faults.injectors import (CommandStall, FaultyController, RotorLoss, SensorFaults, corrupt_output,
                                   rotor_loss_from)
from aphi_faults.routing import (GRAPH_ONLY_FAULTS, KILL_DETECTORS, ROUTES, Route, expected_detectors, faults_at,
                                faults_for)
from aphi_faults.spec import (DEFAULT_DURATIONS_S, DEFAULT_FT_SPIKE_N, DEFAULT_MOCAP_JUMP_M, DEFAULT_ROTOR_INDEX,
                              DEFAULT_ROTOR_MODE, FAULT_NAMES, MAX_FAULT_TIME_S, ROTOR_MODES, FaultSpec, parse_fault,
                              parse_fault_parameter, parse_faults)
from aphi_faults.windows import FaultWindows, Trigger

__all__ = [
    "CommandStall", "DEFAULT_DURATIONS_S", "DEFAULT_FT_SPIKE_N", "DEFAULT_MOCAP_JUMP_M", "DEFAULT_ROTOR_INDEX",
    "DEFAULT_ROTOR_MODE", "FAULT_NAMES", "FaultSpec", "FaultWindows", "FaultyController", "GRAPH_ONLY_FAULTS",
    "KILL_DETECTORS", "MAX_FAULT_TIME_S", "ROTOR_MODES", "ROUTES", "RotorLoss", "Route", "SensorFaults", "Trigger",
    "corrupt_output", "expected_detectors", "faults_at", "faults_for", "parse_fault", "parse_fault_parameter",
    "parse_faults", "rotor_loss_from",
]
