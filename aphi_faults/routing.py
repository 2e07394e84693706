"""The one routing table: which node injects each fault, through which parameter, at which stage.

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
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Route:
    """Where one fault is injected."""

    node: str
    """The graph node that injects it (``launcher`` for node_kill)."""
    parameter: str | None
    """That node's parameter listing the specs (None: the launcher acts itself)."""
    stage: str
    """``sensor`` (samples), ``actuator`` (rotor speeds), ``controller`` (the QP), ``command``
    (the command stream) or ``process`` (a node process)."""


ROUTES = {
    "mocap_dropout": Route("simulator", "sim.faults", "sensor"),
    "mocap_jump": Route("simulator", "sim.faults", "sensor"),
    "imu_nan": Route("simulator", "sim.faults", "sensor"),
    "ft_spike": Route("simulator", "sim.faults", "sensor"),
    "ft_nan": Route("simulator", "sim.faults", "sensor"),
    "qp_fail": Route("nmpc", "nmpc_node.faults", "controller"),
    "command_stall": Route("nmpc", "nmpc_node.faults", "command"),
    "rotor_loss": Route("rotorcraft", "rotorcraft.faults", "actuator"),
    "node_kill": Route("launcher", None, "process"),
}


def faults_for(node: str) -> tuple[str, ...]:
    """The faults ``node`` injects (its parameter's allowed names)."""
    return tuple(name for name, r in ROUTES.items() if r.node == node)


def faults_at(stage: str) -> tuple[str, ...]:
    """The faults injected at ``stage``."""
    return tuple(name for name, r in ROUTES.items() if r.stage == stage)


GRAPH_ONLY_FAULTS = faults_at("process")
"""Faults the in-process loop cannot inject (it has no processes)."""
