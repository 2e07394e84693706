"""launch/aphi.launch.py, without launch_ros (not on the package index): it parses, declares the
arguments of the issue, and -- run against recording stand-ins of the launch API -- starts
exactly the contract's nodes, each an existing executable with existing parameter files."""
from __future__ import annotations

import ast
import importlib.util
import sys
import types
from pathlib import Path

import pytest
import yaml

from conftest import REPO
from aphi_msgs_doc.contract import NODES, TOPICS_FILE

LAUNCH_FILE = REPO / "launch" / "aphi.launch.py"


class _Recorded:
    """A stand-in for a launch action class: keeps its arguments."""

    def __init__(self, *args, **kwargs) -> None:
        self.args, self.kwargs = args, kwargs


class _Configuration:
    def __init__(self, name: str) -> None:
        self.name = name

    def perform(self, context) -> str:
        return context[self.name]


def _stub_modules() -> dict[str, types.ModuleType]:
    mods = {name: types.ModuleType(name) for name in
            ("launch", "launch.actions", "launch.substitutions", "launch_ros", "launch_ros.actions")}
    mods["launch"].LaunchDescription = _Recorded
    for cls in ("DeclareLaunchArgument", "ExecuteProcess", "OpaqueFunction"):
        setattr(mods["launch.actions"], cls, type(cls, (_Recorded,), {}))
    mods["launch.substitutions"].LaunchConfiguration = _Configuration
    mods["launch_ros.actions"].Node = type("Node", (_Recorded,), {})
    return mods


@pytest.fixture
def launch_module(monkeypatch):
    for name, mod in _stub_modules().items():
        monkeypatch.setitem(sys.modules, name, mod)
    spec = importlib.util.spec_from_file_location("aphi_launch_file", LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _actions(module, tmp_path: Path, **args):
    desc = module.generate_launch_description()
    entities = desc.args[0]
    declared = {e.args[0]: e.kwargs["default_value"] for e in entities
                if type(e).__name__ == "DeclareLaunchArgument"}
    context = {**declared, "out": str(tmp_path), **args}
    opaque, = [e for e in entities if type(e).__name__ == "OpaqueFunction"]
    return declared, opaque.kwargs["function"](context)


def test_launch_file_parses_and_imports_launch_ros():
    tree = ast.parse(LAUNCH_FILE.read_text(), filename=str(LAUNCH_FILE))
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert {"launch", "launch.actions", "launch_ros.actions"} <= imported
    assert any(isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description"
               for n in tree.body)


def test_launch_file_starts_exactly_the_contracts_nodes(launch_module, tmp_path):
    declared, actions = _actions(launch_module, tmp_path, namespace="robot1")
    assert set(declared) == {"scenario", "mode", "namespace", "record", "out"}
    nodes = [a for a in actions if type(a).__name__ == "Node"]
    assert [n.kwargs["name"] for n in nodes] == list(NODES)
    setup_text = (REPO / "setup.py").read_text()
    scripts = yaml.safe_load(Path(TOPICS_FILE).read_text())["nodes"]
    assert "NODE_MODULES.items()" in setup_text  # setup.py's console scripts are the contract's
    bindir = Path(sys.executable).parent
    for n in nodes:
        assert n.kwargs["package"] == "aphi" and n.kwargs["namespace"] == "robot1"
        assert n.kwargs["executable"] == n.kwargs["name"] and n.kwargs["executable"] in scripts
        assert (bindir / n.kwargs["executable"]).is_file()  # the installed console script
        files = [p for p in n.kwargs["parameters"] if isinstance(p, str)]
        assert files and all(Path(f).is_file() for f in files), files
        overrides, = [p for p in n.kwargs["parameters"] if isinstance(p, dict)]
        assert overrides["sim.mode"] == "lockstep"
        assert overrides.get("use_sim_time") is (None if n.kwargs["name"] == "simulator" else True)
    recorder, = [a for a in actions if type(a).__name__ == "ExecuteProcess"]
    cmd = recorder.kwargs["cmd"]
    assert cmd[1:3] == ["-m", "aphi.tools.recorder"] and "--params-file" in cmd
    assert all(n.kwargs["parameters"][-1]["sim.wait_for_recorder"] is True for n in nodes)


def test_launch_file_without_recording_and_bad_arguments(launch_module, tmp_path):
    _, actions = _actions(launch_module, tmp_path, record="false", mode="realtime")
    assert [type(a).__name__ for a in actions] == ["Node"] * len(NODES)
    assert all(a.kwargs["parameters"][-1]["sim.mode"] == "realtime" for a in actions)
    with pytest.raises(ValueError, match="mode"):
        _actions(launch_module, tmp_path, mode="fast")
    with pytest.raises(ValueError, match="record"):
        _actions(launch_module, tmp_path, record="maybe")


def test_setup_installs_the_launch_file():
    text = (REPO / "setup.py").read_text()
    assert '(f"share/{PACKAGE}/launch", glob("launch/*.launch.py"))' in text
