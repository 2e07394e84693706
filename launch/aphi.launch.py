"""``ros2 launch aphi aphi.launch.py scenario:=NAME [mode:=lockstep|realtime] [namespace:=NS]
[record:=true|false] [out:=DIR]``: the node graph of a scenario on a full ROS 2 install.

The same graph ``aphi launch`` starts in the venv (aphi/tools/launcher.py, which stays the
command there): one process per node of the topic contract (aphi_msgs_doc/topics.yaml), each
with every file of the package's config/ and the scenario's parameters as parameter files, the
time mode, ``use_sim_time`` (all but the simulator, which is the clock), and with ``record`` the
recorder (``python3 -m aphi.tools.recorder``, DIR/run.mcap with /tf, /tf_static and the scene
markers) that the simulator waits for before t = 0.  ``namespace`` pushes every node into NS.
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

ARGUMENTS = {
    "scenario": ("hybrid_push_low", "scenario name (share/aphi/config/scenarios/NAME.yaml) or YAML path"),
    "mode": ("lockstep", "lockstep (deterministic) or realtime"),
    "namespace": ("", "namespace of every node (empty: none)"),
    "record": ("true", "write OUT/run.mcap with the recorder"),
    "out": ("", "output directory (default: a new temporary directory)"),
}


def _true(text: str) -> bool:
    if text.lower() not in ("true", "false", "1", "0"):
        raise ValueError(f"record:={text!r}: expected true or false")
    return text.lower() in ("true", "1")


def _graph(context, *args, **kwargs):
    """The recorder (with record) and the contract's nodes, resolved at launch time."""
    from aphi.scenario import load_scenario
    from aphi.tools.launcher import (MODES, WAIT_FOR_RECORDER_PARAM, config_files,
                                     node_params, _write_scenario_parameters)
    from aphi_msgs_doc.contract import NODES, TOPICS_FILE

    value = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    if value["mode"] not in MODES:
        raise ValueError(f"mode:={value['mode']!r}: expected one of {MODES}")
    record = _true(value["record"])
    out = Path(value["out"] or tempfile.mkdtemp(prefix="aphi-launch-"))
    out.mkdir(parents=True, exist_ok=True)
    sc = load_scenario(value["scenario"])
    files = [str(f) for f in config_files()] + [
        str(sc.source), str(_write_scenario_parameters(sc, out / "scenario_params.yaml"))]
    actions = []
    if record:
        actions.append(ExecuteProcess(
            cmd=[sys.executable, "-m", "aphi.tools.recorder", "--out", str(out / "run.mcap"),
                 "--use-sim-time", "--expect", str(TOPICS_FILE)]
            + [a for f in files for a in ("--params-file", f)],
            name="recorder", output="screen"))
    for name in NODES:
        own = {WAIT_FOR_RECORDER_PARAM: True} if record else {}  # aphi_ros/matching.py
        params = node_params(name, mode=value["mode"], seed=None, extra_params=None, own_params=own)
        actions.append(Node(package="aphi", executable=name, name=name,
                            namespace=value["namespace"], parameters=files + [params],
                            output="screen"))
    return actions


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, (default, text) in ARGUMENTS.items()]
        + [OpaqueFunction(function=_graph)])
