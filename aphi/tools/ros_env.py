"""Environment helpers shared by the launcher, the recorder and the inspector.

Everything here works without a sourced ROS 2 setup file: the ROS 2 wheels in the venv install
the interface definitions under ``<venv>/share/<pkg>/msg`` and an ament index under
``<venv>/share/ament_index``, so the venv prefix is treated like one more ament prefix.

ROS domain IDs.  Fast DDS maps a domain to UDP ports ``7400 + 250 * domain + offset + 2 *
participant``.  On Linux the ports of domains 0..101 stay below the ephemeral range (32768 and
up), which is why ROS 2 recommends that range; domain 0 is everyone's default.  So a private
domain is picked from 1..101, starting from one derived from the pid, and claimed with an
advisory lock file so that two launchers (or two tests) on one machine never share a domain.
"""
from __future__ import annotations

import fcntl
import importlib
import os
import sys
import tempfile
from pathlib import Path

#: Domain IDs whose Fast DDS ports stay out of the Linux ephemeral port range.
DOMAIN_MIN, DOMAIN_MAX = 1, 101

ERR_BAD_DOMAIN = "ROS_DOMAIN_ID must be an integer in 0..232 (got {value!r})"
ERR_NO_DOMAIN = "no free ROS domain in {lo}..{hi}: every lock in {dir} is held"
ERR_BAD_TYPE = "not a message type name of the form pkg/msg/Type: {name!r}"


class DomainClaim:
    """A ROS domain ID held by this process (an advisory lock on a file in the temp dir).

    The lock disappears with the process, so a crashed launcher never leaks its domain.
    """

    def __init__(self, domain_id: int, fd: int | None) -> None:
        self.domain_id = domain_id
        self._fd = fd

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> "DomainClaim":
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

    def __int__(self) -> int:
        return self.domain_id


def _lock_dir() -> Path:
    path = Path(tempfile.gettempdir()) / "aphi-ros-domains"
    path.mkdir(exist_ok=True)
    return path


def _try_lock(domain_id: int) -> int | None:
    fd = os.open(_lock_dir() / f"{domain_id}.lock", os.O_CREAT | os.O_RDWR, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


def claim_domain_id(preferred: int | None = None) -> DomainClaim:
    """Claim a ROS domain ID.

    With ``preferred`` given, that ID is used as is (locked if the lock is free, otherwise
    used unlocked: the caller asked for it).  Without it, the first free ID in 1..101 is taken,
    starting from one derived from the pid.
    """
    if preferred is not None:
        check_domain_id(preferred)
        return DomainClaim(preferred, _try_lock(preferred))
    span = DOMAIN_MAX - DOMAIN_MIN + 1
    start = (os.getpid() * 7919) % span
    for k in range(span):
        domain_id = DOMAIN_MIN + (start + k) % span
        fd = _try_lock(domain_id)
        if fd is not None:
            return DomainClaim(domain_id, fd)
    raise RuntimeError(ERR_NO_DOMAIN.format(lo=DOMAIN_MIN, hi=DOMAIN_MAX, dir=_lock_dir()))


def check_domain_id(value: object) -> int:
    """Return ``value`` as a domain ID, or raise ValueError (Fast DDS default ports: 0..232)."""
    try:
        domain_id = int(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(ERR_BAD_DOMAIN.format(value=value)) from None
    if not 0 <= domain_id <= 232:
        raise ValueError(ERR_BAD_DOMAIN.format(value=value))
    return domain_id


def ament_prefixes(env: dict[str, str] | None = None) -> list[Path]:
    """The ament prefixes: AMENT_PREFIX_PATH, then the venv prefix (where the wheels live)."""
    env = os.environ if env is None else env
    prefixes = [Path(p) for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    venv = Path(sys.prefix)
    if venv not in prefixes:
        prefixes.append(venv)
    return prefixes


FASTDDS_PROFILE = Path(__file__).resolve().parents[2] / "aphi_ros" / "fastdds_profile.xml"
"""The graph's Fast DDS profile (the reliable protocol's timing, no QoS: docs/GRAPH_COST.md)."""
FASTDDS_PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
"""The variables Fast DDS reads its XML profile from; a profile the user gives is kept."""


def ros_env(domain_id: int, base: dict[str, str] | None = None) -> dict[str, str]:
    """A child-process environment: private domain, loopback discovery, unbuffered output, the
    graph's Fast DDS profile (:data:`FASTDDS_PROFILE`, unless one is given)."""
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(check_domain_id(domain_id))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_LOCALHOST_ONLY", None)  # deprecated in Jazzy; warns when set with the above
    env["PYTHONUNBUFFERED"] = "1"
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(str(p) for p in ament_prefixes(env))
    if not any(env.get(k) for k in FASTDDS_PROFILE_VARS):
        env[FASTDDS_PROFILE_VARS[0]] = str(FASTDDS_PROFILE)
    return env


def apply_ros_env(domain_id: int | None = None) -> int:
    """Set up this process's environment for rclpy (before ``rclpy.init``); return the domain.

    ``domain_id`` None keeps ROS_DOMAIN_ID from the environment (0 if unset).
    """
    if domain_id is None:
        domain_id = check_domain_id(os.environ.get("ROS_DOMAIN_ID", "0") or "0")
    os.environ.update(ros_env(domain_id))
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    return domain_id


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """``'geometry_msgs/msg/Wrench'`` (or ``'geometry_msgs/Wrench'``) -> (pkg, 'msg', Type)."""
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts):
        raise ValueError(ERR_BAD_TYPE.format(name=type_name))
    return parts[0], parts[1], parts[2]


def import_message_type(type_name: str) -> type:
    """The Python class of a message type name as the graph API reports it."""
    pkg, kind, name = split_type_name(type_name)
    module = importlib.import_module(f"{pkg}.{kind}")
    try:
        return getattr(module, name)
    except AttributeError:
        raise ValueError(ERR_BAD_TYPE.format(name=type_name)) from None


#: Interface definitions shipped with aphi for packages that are not on the package index
#: (tf2_msgs/msg/TFMessage): used only when no ament prefix has the package.
SHIPPED_INTERFACES = Path(__file__).resolve().with_name("interfaces")


def interface_file(pkg: str, kind: str, name: str, env: dict[str, str] | None = None) -> Path:
    """The installed ``<prefix>/share/<pkg>/<kind>/<name>.<kind>`` definition file (or the copy
    in :data:`SHIPPED_INTERFACES` when no prefix has it)."""
    for base in [p / "share" for p in ament_prefixes(env)] + [SHIPPED_INTERFACES]:
        path = base / pkg / kind / f"{name}.{kind}"
        if path.is_file():
            return path
    searched = ", ".join(str(p / "share") for p in ament_prefixes(env))
    raise FileNotFoundError(f"no definition of {pkg}/{kind}/{name} under {searched}")


def subscription_qos(node, topic: str, depth: int = 100):
    """A QoS that matches every current publisher of ``topic`` (what ``ros2 bag`` does).

    Reliable only if every publisher is reliable, transient-local only if every publisher is;
    otherwise best-effort / volatile, which match any publisher.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    infos = node.get_publishers_info_by_topic(topic)
    reliable = bool(infos) and all(
        i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
    latched = bool(infos) and all(
        i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )
