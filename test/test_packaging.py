"""The package as a ROS 2 user sees it: colcon layout, console scripts, core/node boundary."""
from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from conftest import REPO

from aphi_msgs_doc.contract import NODES  # noqa: E402  (the one list of the nodes)
FORBIDDEN = ("rclpy", "geometry_msgs", "sensor_msgs", "nav_msgs", "std_msgs", "std_srvs", "trajectory_msgs",
             "diagnostic_msgs", "rosgraph_msgs", "visualization_msgs", "builtin_interfaces", "rosidl_runtime_py")


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def test_core_packages_import_no_ros():
    core_files = [p for d in (REPO / "aphi_control" / "core", REPO / "aphi_sim" / "core", REPO / "aphi_base",
                              REPO / "aphi_faults") for p in d.rglob("*.py")]
    assert len(core_files) > 10
    offenders = {str(p.relative_to(REPO)): sorted(_imports(p) & set(FORBIDDEN)) for p in core_files}
    offenders = {k: v for k, v in offenders.items() if v}
    assert not offenders, f"core modules import ROS: {offenders}"


def test_package_xml_declares_runtime_dependencies():
    root = ET.parse(REPO / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == "aphi"
    deps = {e.text for e in root.findall("exec_depend")}
    for dep in ("rclpy", "geometry_msgs", "sensor_msgs", "nav_msgs", "std_msgs", "std_srvs", "trajectory_msgs",
                "diagnostic_msgs", "rosgraph_msgs"):
        assert dep in deps, dep
    assert root.find("export/build_type").text == "ament_python"
    assert (REPO / "resource" / "aphi").is_file()


PIP_ONLY = ("casadi", "mujoco", "mcap", "mcap_ros2", "foxglove", "imageio_ffmpeg")
"""Imported packages without a rosdep key: package.xml says how they are installed."""


def test_package_xml_declares_every_ros_package_the_code_imports():
    """Every top-level import of the package modules and launch/ that is a ROS package (it has
    share/<name>/package.xml in a prefix, or is part of launch) is an exec_depend; the pip-only
    ones are named in package.xml's install note and pinned in requirements.txt."""
    from aphi.tools import ros_env

    root = ET.parse(REPO / "package.xml").getroot()
    deps = {e.text for e in root.findall("exec_depend")}
    files = [p for d in ("aphi", "aphi_base", "aphi_control", "aphi_sim", "aphi_faults", "aphi_ros",
                         "aphi_msgs_doc", "launch") for p in (REPO / d).rglob("*.py")]
    imported = set().union(*(_imports(p) for p in files))
    prefixes = ros_env.ament_prefixes()
    ros = {m for m in imported if m in ("launch", "launch_ros")
           or any((p / "share" / m / "package.xml").is_file() for p in prefixes)}
    assert {"rclpy", "rcl_interfaces", "builtin_interfaces", "ament_index_python"} <= ros
    assert ros - deps == set()
    assert {"ros2launch", "tf2_msgs", "visualization_msgs"} <= deps
    xml_text = (REPO / "package.xml").read_text()
    requirements = (REPO / "requirements.txt").read_text()
    for name in PIP_ONLY:
        assert name in imported, name
        pip_name = {"mcap_ros2": "mcap-ros2-support", "foxglove": "foxglove-sdk"}.get(name, name.replace("_", "-"))
        assert f"{pip_name}==" in xml_text and f"{pip_name}==" in requirements, name


def test_console_scripts_installed_in_venv():
    bindir = Path(sys.executable).parent
    for name in [*NODES, "aphi"]:
        assert (bindir / name).is_file(), f"console script {name} missing from {bindir}"


def test_colcon_build_layout(tmp_path):
    """colcon builds the package and installs the console scripts where `ros2 run` looks."""
    src = tmp_path / "src" / "aphi"
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(".venv", ".git", "build", "install", "log", "out",
                                                              "*.egg-info", "__pycache__", ".pytest_cache"))
    colcon = str(Path(sys.executable).parent / "colcon")
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}:{env.get('PATH', '')}"
    proc = subprocess.run([colcon, "build", "--base-paths", str(tmp_path / "src"),
                           "--build-base", str(tmp_path / "build"), "--install-base", str(tmp_path / "install"),
                           "--event-handlers", "console_direct-"],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    prefix = tmp_path / "install" / "aphi"
    for name in NODES:
        exe = prefix / "lib" / "aphi" / name
        assert exe.is_file() and os.access(exe, os.X_OK), f"{exe} missing"
    assert (prefix / "share" / "aphi" / "package.xml").is_file()
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "aphi").is_file()
    assert (prefix / "share" / "aphi" / "config" / "robot.yaml").is_file()
    assert (prefix / "share" / "aphi" / "launch" / "aphi.launch.py").is_file()
    assert list(prefix.glob("lib/python3*/site-packages/aphi/tools/interfaces/tf2_msgs/msg/TFMessage.msg"))
