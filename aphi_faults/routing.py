"""The one routing table: which node injects each fault, through which parameter, at which stage,
and which detectors are expected to see it.

The in-process loop (:mod:`aphi.harness`) injects each fault at the same stage as the node
that owns it in the graph, with the same injector object:

==============  ===========  ====================  ===========  ==================================
fault           node         parameter             stage        injector
==============  ===========  ====================  ===========  ==================================
mocap_dropout   simulator    sim.faults            sensor       :class:`~aphi_faults.SensorFaults`
mocap_jump      simulator    sim.faults            sensor       :class:`~aphi_faults.SensorFaults`
imu_nan         simulator    sim.faults            sensor       :class:`~aphi_faults.SensorFaults`
ft_spike        simulator    sim.faults            sensor       :class:`~aphi_faults.SensorFaults`
ft_nan          simulator    sim.faults            sensor       :class:`~aphi_faults.SensorFaults`
qp_fail         nmpc         nmpc_node.faults      controller   :class:`~aphi_faults.FaultyController`
command_stall   nmpc         nmpc_node.faults      command      :class:`~aphi_faults.CommandStall`
rotor_loss      rotorcraft   rotorcraft.faults     actuator     :class:`~aphi_faults.RotorLoss`
node_kill       launcher     (``--fault``)         process      the launcher's SIGKILL (graph only)
==============  ===========  ====================  ===========  ==================================

Each route also names the detectors expected to react to its fault (:attr:`Route.detectors`,
any one of them; :func:`expected_detectors`): the fault campaign counts a fault as detected only
when one of these fires after the fault first acted and not in the run without fault.  The names
are those of the campaign's detectors (:mod:`aphi.experiments.faults`): in-process the counters
and flags of the estimator, the F/T filter, the NMPC and the rotorcraft rule; in the graph the same
counters read from /diagnostics, plus the nmpc node's stream-down events, the rotorcraft node's
rate watchdogs and the simulator's lockstep timeouts.

==============  ===============================================  ==================================
fault           expected detectors (in-process)                  in the graph, where different
==============  ===============================================  ==================================
mocap_dropout   estimator.mocap_age, estimator.invalid
mocap_jump      estimator.mocap_rejected_gate
imu_nan         estimator.imu_rejected                           + estimator.imu_rejected_msgs (pom
                                                                 drops the NaN message unconverted)
ft_spike        ft_filter.rejected_spikes
ft_nan          ft_filter.rejected_nonfinite
qp_fail         nmpc.qp_failures
command_stall   input_watchdog.trips
rotor_loss      rotor_failure_detector
node_kill       (graph only)                                     by the killed node,
                                                                 :data:`KILL_DETECTORS`
==============  ===============================================  ==================================
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Route:
    """Where one fault is injected, and what is expected to detect it."""

    node: str
    """The graph node that injects it (``launcher`` for node_kill)."""
    parameter: str | None
    """That node's parameter listing the specs (None: the launcher acts itself)."""
    stage: str
    """``sensor`` (samples), ``actuator`` (rotor speeds), ``controller`` (the QP), ``command``
    (the command stream) or ``process`` (a node process)."""
    detectors: tuple[str, ...] = ()
    """The detectors expected to react to the fault, in-process names (any one of them)."""
    graph_detectors: tuple[str, ...] | None = None
    """The same through the node graph (None: the in-process names; node_kill: by the killed node,
    :data:`KILL_DETECTORS`)."""


ROUTES = {
    "mocap_dropout": Route("simulator", "sim.faults", "sensor", ("estimator.mocap_age", "estimator.invalid")),
    "mocap_jump": Route("simulator", "sim.faults", "sensor", ("estimator.mocap_rejected_gate",)),
    "imu_nan": Route("simulator", "sim.faults", "sensor", ("estimator.imu_rejected",),
                     ("estimator.imu_rejected", "estimator.imu_rejected_msgs")),
    "ft_spike": Route("simulator", "sim.faults", "sensor", ("ft_filter.rejected_spikes",)),
    "ft_nan": Route("simulator", "sim.faults", "sensor", ("ft_filter.rejected_nonfinite",)),
    "qp_fail": Route("nmpc", "nmpc_node.faults", "controller", ("nmpc.qp_failures",)),
    "command_stall": Route("nmpc", "nmpc_node.faults", "command", ("input_watchdog.trips",)),
    "rotor_loss": Route("rotorcraft", "rotorcraft.faults", "actuator", ("rotor_failure_detector",)),
    "node_kill": Route("launcher", None, "process"),
}

KILL_DETECTORS = {
    "maneuver": ("nmpc.reference_down",),
    "admittance": ("nmpc.reference_down",),
    "pom": ("nmpc.odometry_down",),
    "ft_bridge": ("nmpc.force_down",),
    "nmpc": ("rotorcraft.command_rate_trips", "input_watchdog.trips"),
    "rotorcraft": ("simulator.lockstep_timeouts",),
}
"""node_kill's expected detectors by killed node (graph names): the nmpc node's stream-down event of
the stream the node feeds (maneuver: /desired, the hybrid and impedance controllers' reference;
admittance: /reference, the cascaded controller's only, so with the others nothing depends on it);
a killed nmpc leaves the rotorcraft without commands (its command-rate and input watchdogs), a
killed rotorcraft the simulator without speeds (its lockstep timeouts)."""


def faults_for(node: str) -> tuple[str, ...]:
    """The faults ``node`` injects (its parameter's allowed names)."""
    return tuple(name for name, r in ROUTES.items() if r.node == node)


def faults_at(stage: str) -> tuple[str, ...]:
    """The faults injected at ``stage``."""
    return tuple(name for name, r in ROUTES.items() if r.stage == stage)


GRAPH_ONLY_FAULTS = faults_at("process")
"""Faults the in-process loop cannot inject (it has no processes)."""


def expected_detectors(fault: str, graph: bool = False, killed_node: str | None = None) -> tuple[str, ...]:
    """The detectors expected to react to ``fault`` (a name), in-process or through the graph
    (``graph``); node_kill's depend on ``killed_node`` (none in-process: it is graph only)."""
    route = ROUTES[fault]
    if route.stage == "process":
        return KILL_DETECTORS.get(killed_node, ()) if graph else ()
    if graph and route.graph_detectors is not None:
        return route.graph_detectors
    return route.detectors
