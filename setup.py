"""ament_python package ``aphi``.

The ROS 2 wheels (rclpy, *_msgs) are deliberately not in ``install_requires``: on a full ROS 2
install they come from the distribution (package.xml declares them), and pip-installing the
wheels there would shadow them.  The venv's ``requirements.txt`` is where the wheels belong.
"""
from glob import glob
from pathlib import Path

import yaml
from setuptools import find_packages, setup

PACKAGE = "aphi"

# The nodes and their modules: the topic contract is their one list (aphi_msgs_doc/topics.yaml).
with open(Path(__file__).resolve().parent / "aphi_msgs_doc" / "topics.yaml", encoding="utf-8") as f:
    NODE_MODULES = yaml.safe_load(f)["nodes"]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={
        "aphi_sim": ["models/*.xml", "models/*.j2", "core/*.c"],
        "aphi_base": ["*.c"],
        "aphi_control": ["core/qp/*.c", "core/*.c"],
        "aphi_msgs_doc": ["*.yaml", "*.md"],
        "aphi_ros": ["*.xml"],
        "aphi": ["tools/interfaces/*/msg/*.msg"],
    },
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/config/scenarios", glob("config/scenarios/*.yaml")),
        (f"share/{PACKAGE}/config/schema", glob("config/schema/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),  # ros2 launch aphi aphi.launch.py
    ],
    install_requires=["setuptools", "numpy", "scipy", "pyyaml", "casadi", "mujoco", "matplotlib"],
    zip_safe=False,
    maintainer="aphi developers",
    maintainer_email="dev@aphi.invalid",
    description="NMPC for contact-based aerial physical interaction with a fully-actuated hexarotor",
    license="BSD-3-Clause",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [f"{n} = {m}:main" for n, m in NODE_MODULES.items()]
        + ["aphi = aphi.cli:main"],
    },
)
