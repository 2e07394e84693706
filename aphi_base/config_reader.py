"""Reading ``ros__parameters`` YAML into checked Python values.

A parameter file has the ROS 2 layout::

    /**:                      # or a node name
      ros__parameters:
        robot:
          mass: 3.061

:func:`load_ros_parameters` returns the merged ``ros__parameters`` mapping; :class:`Reader`
walks it and raises :class:`~aphi_base.errors.ConfigError` naming the file, the dotted
key, the value and what was expected, for every missing key, wrong type or bad value.
"""
from __future__ import annotations

import copy
import math
import os
import re
import sys
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence, TypeVar

import yaml

from aphi_base.errors import ConfigError

_T = TypeVar("_T")

PACKAGE = "aphi"
CONFIG_FILES = ("robot.yaml", "sensors.yaml", "world.yaml", "controllers.yaml", "estimator.yaml", "nodes.yaml")
"""The packaged parameter files, in load order: every parameter's default value is in exactly one of
them (under ``/**`` or the node's name); types, units and validation are in ``config/schema/``."""



class _Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """The safe loader (libyaml's parser when PyYAML has it), reading an exponent without a dot
    (``1e-9``) as a number, as YAML 1.2 and ROS 2's parameter parser do (YAML 1.1, PyYAML's
    default, reads it as a string, so ``qp_tol: 1e-9`` or ``-p nmpc.qp_tol:=1e-9`` was refused as
    "expected a number")."""


_Loader.add_implicit_resolver("tag:yaml.org,2002:float",
                              re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
                              list("-+0123456789"))
_LOADER = _Loader


def safe_load(stream):
    """``yaml.safe_load`` with libyaml's parser when PyYAML has it (the same documents, about 10x
    faster: every node parses the config and the schema at start), and ``1e-9`` a number
    (:class:`_Loader`)."""
    return yaml.load(stream, Loader=_LOADER)  # noqa: S506 - a safe loader


def config_dir() -> Path:
    """The folder holding the package's parameter YAML.

    Order: ``$APHI_CONFIG_DIR``; the source tree's ``config/`` (pip ``-e`` and checkouts);
    ``share/aphi/config`` of the ament index (colcon install); ``<sys.prefix>/share/aphi/config``.
    """
    env = os.environ.get("APHI_CONFIG_DIR")
    if env:
        return Path(env)
    src = Path(__file__).resolve().parents[1] / "config"
    if (src / "robot.yaml").is_file():
        return src
    try:  # pragma: no cover - only on a full ROS install
        from ament_index_python.packages import get_package_share_directory

        share = Path(get_package_share_directory(PACKAGE)) / "config"
        if share.is_dir():
            return share
    except Exception:  # noqa: BLE001 - ament index absent or package not registered
        pass
    return Path(sys.prefix) / "share" / PACKAGE / "config"


def load_ros_parameters(path: str | os.PathLike, node: str | None = None) -> dict:
    """Merge the ``ros__parameters`` of ``/**`` and of ``node`` (if given) from one YAML file.

    Raises ConfigError if the file is missing, is not YAML, or has no ``ros__parameters``.
    """
    source = str(path)
    try:
        with open(path, "rb") as fh:
            text = fh.read()
    except FileNotFoundError:
        raise ConfigError(source, "<file>", None, "an existing YAML file") from None
    key = (text, node)
    if key not in _PARSED:
        _PARSED[key] = _merged_parameters(source, text, node)
        while len(_PARSED) > _PARSED_MAX:
            del _PARSED[next(iter(_PARSED))]
    return copy.deepcopy(_PARSED[key])


_PARSED: dict[tuple[bytes, str | None], dict] = {}
"""Merged parameters by (file content, node): a file read again with the same bytes is not parsed
again (the loaders, each node and every campaign run read the same few files; YAML parsing was
most of a loader's time).  Keyed on the content, never the path or its mtime, so an edited file is
always parsed anew; the caller gets a deep copy it may change."""
_PARSED_MAX = 64


def _merged_parameters(source: str, text: bytes, node: str | None) -> dict:
    try:
        doc = safe_load(text.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ConfigError(source, "<file>", str(exc), "UTF-8 text") from None
    except yaml.YAMLError as exc:
        raise ConfigError(source, "<file>", str(exc).splitlines()[0], "valid YAML") from None
    if not isinstance(doc, Mapping):
        raise ConfigError(source, "<top level>", doc, "a mapping of node names")
    merged: dict = {}
    found = False
    for name in ("/**", node, f"/{node}" if node else None):
        if name is None or name not in doc:
            continue
        section = doc[name]
        if not isinstance(section, Mapping) or "ros__parameters" not in section:
            raise ConfigError(source, f"{name}.ros__parameters", section, "a 'ros__parameters' mapping")
        params = section["ros__parameters"]
        if not isinstance(params, Mapping):
            raise ConfigError(source, f"{name}.ros__parameters", params, "a mapping")
        _deep_merge(merged, params)
        found = True
    if not found:
        raise ConfigError(source, "<top level>", sorted(map(str, doc)), f"a '/**' or '{node}' section")
    return merged


def is_finite_number(x) -> bool:
    """``x`` is an int or a float (not a bool) and finite."""
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def check_positive(source: str, obj: object, keys: Iterable[str]) -> None:
    """ConfigError naming ``source`` and the first attribute of ``keys`` on ``obj`` (a parameter
    dataclass checking itself) that is not a finite number > 0."""
    for key in keys:
        v = getattr(obj, key)
        if not (is_finite_number(v) and v > 0.0):
            raise ConfigError(source, key, v, "a finite number > 0")


_OVERRIDES: dict = {}
"""This process's ``-p NAME:=VALUE`` overrides of the packaged config, nested (``aphi.overrides``
checks and installs them; ``scenario.*`` names are the scenario loader's, not here)."""


def set_overrides(nested: Mapping) -> None:
    """Replace this process's overrides of the packaged config (nested ``{section: {...}}``)."""
    _OVERRIDES.clear()
    _deep_merge(_OVERRIDES, nested)


def with_overrides(params: Mapping) -> dict:
    """``params`` (packaged values) with this process's overrides over them (a new dict)."""
    out: dict = {}
    _deep_merge(out, params)
    _deep_merge(out, _OVERRIDES)
    return out


def load_config(build: Callable[..., _T], default_name: str, path: str | os.PathLike | None = None,
                node: str | None = None, **options: Any) -> _T:
    """``build(params, source, **options)`` on the ``ros__parameters`` of ``path`` (default:
    ``config_dir() / default_name``) for ``node`` (:func:`load_ros_parameters`); ``source`` is
    the file's path, for error messages.  The one rule of every ``load_*`` of the core.  The
    packaged file (no ``path``) gets this process's ``-p`` overrides (:func:`set_overrides`)."""
    p = Path(path) if path is not None else config_dir() / default_name
    params = load_ros_parameters(p, node)
    if path is None and _OVERRIDES:
        params = with_overrides(params)
        p = Path(f"{p} (with -p overrides)")
    return build(params, str(p), **options)


def load_merged(paths: Iterable[str | os.PathLike], node: str | None = None) -> dict:
    """Merge several parameter files in order (later files override earlier ones)."""
    merged: dict = {}
    for p in paths:
        _deep_merge(merged, load_ros_parameters(p, node))
    return merged


def packaged_parameters(node: str | None = None, directory: str | os.PathLike | None = None) -> dict:
    """The merged ``ros__parameters`` of the packaged :data:`CONFIG_FILES` that apply to ``node``
    (its ``/**`` sections, then its own, file by file); files without either are skipped."""
    merged: dict = {}
    d = Path(directory) if directory is not None else config_dir()
    for fname in CONFIG_FILES:
        path = d / fname
        if not path.is_file():
            continue
        with open(path, encoding="utf-8") as fh:
            doc = safe_load(fh) or {}
        for key in ("/**", node, f"/{node}" if node else None):
            section = doc.get(key) if key else None
            if isinstance(section, Mapping) and isinstance(section.get("ros__parameters"), Mapping):
                _deep_merge(merged, section["ros__parameters"])
    if directory is None and _OVERRIDES:
        _deep_merge(merged, _OVERRIDES)
    return merged


def unflatten(flat: Mapping[str, Any]) -> dict:
    """``{'robot.mass': 3.0}`` -> ``{'robot': {'mass': 3.0}}`` (ROS parameter names to nesting)."""
    nested: dict = {}
    for key, value in flat.items():
        parts = key.split(".")
        cur = nested
        for part in parts[:-1]:
            cur = cur.setdefault(part, {})
        cur[parts[-1]] = value
    return nested


def flatten(nested: Mapping[str, Any], prefix: str = "") -> dict:
    """Inverse of :func:`unflatten`: nested mapping -> dotted ROS parameter names."""
    out: dict = {}
    for key, value in nested.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, name + "."))
        else:
            out[name] = value
    return out


def _deep_merge(dst: dict, src: Mapping) -> None:
    for key, value in src.items():
        if isinstance(value, Mapping) and isinstance(dst.get(key), dict):
            _deep_merge(dst[key], value)
        elif isinstance(value, Mapping):
            dst[key] = {}
            _deep_merge(dst[key], value)
        else:
            dst[key] = value


class Reader:
    """Typed, checked access to one section of a mapping that has no schema (scenario files).

    ``Reader(params, source="config/scenarios/x.yaml", prefix="scenario")`` reads ``scenario.*``
    keys; every error names ``source`` and the full dotted key.  There are no defaults: a missing
    key is an error.  Parameters of the nodes are checked by :mod:`aphi_base.schema` instead.
    """

    def __init__(self, params: Mapping, source: str, prefix: str = "") -> None:
        self.source = source
        self.prefix = prefix
        if not isinstance(params, Mapping):
            raise ConfigError(source, prefix or "<top level>", params, "a mapping")
        self._params = params

    def key(self, name: str) -> str:
        return f"{self.prefix}.{name}" if self.prefix else name

    def error(self, name: str, value: object, expected: str) -> ConfigError:
        return ConfigError(self.source, self.key(name), value, expected)

    def has(self, name: str) -> bool:
        return name in self._params

    def raw(self, name: str) -> Any:
        if name not in self._params:
            raise self.error(name, "<missing>", "this key to be present")
        return self._params[name]

    def section(self, name: str) -> "Reader":
        value = self.raw(name)
        if not isinstance(value, Mapping):
            raise self.error(name, value, "a mapping")
        return Reader(value, self.source, self.key(name))

    def keys(self) -> list[str]:
        return [str(k) for k in self._params]

    def number(
        self,
        name: str,
        *,
        positive: bool = False,
        nonnegative: bool = False,
        lo: float | None = None,
        hi: float | None = None,
    ) -> float:
        """A finite real number, optionally range-checked (``lo <= x <= hi``)."""
        value = self.raw(name)
        return self._check_number(name, value, positive, nonnegative, lo, hi)

    def integer(self, name: str, *, lo: int | None = None, hi: int | None = None) -> int:
        value = self.raw(name)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, value, "an integer")
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            raise self.error(name, value, f"an integer in [{lo}, {hi}]")
        return int(value)

    def boolean(self, name: str) -> bool:
        value = self.raw(name)
        if not isinstance(value, bool):
            raise self.error(name, value, "true or false")
        return value

    def string(self, name: str, *, choices: Sequence[str] | None = None) -> str:
        value = self.raw(name)
        if not isinstance(value, str) or not value:
            raise self.error(name, value, "a non-empty string")
        if choices is not None and value not in choices:
            raise self.error(name, value, f"one of {sorted(choices)}")
        return value

    def vector(
        self,
        name: str,
        length: int | None = None,
        *,
        positive: bool = False,
        nonnegative: bool = False,
        lo: float | None = None,
        hi: float | None = None,
    ) -> tuple[float, ...]:
        """A list of finite numbers of the given length, each optionally range-checked."""
        value = self.raw(name)
        if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence):
            raise self.error(name, value, f"a list of {length if length is not None else ''} numbers".replace("  ", " "))
        if length is not None and len(value) != length:
            raise self.error(name, value, f"a list of exactly {length} numbers (got {len(value)})")
        if len(value) == 0:
            raise self.error(name, value, "a non-empty list of numbers")
        out = []
        for i, item in enumerate(value):
            out.append(self._check_number(f"{name}[{i}]", item, positive, nonnegative, lo, hi))
        return tuple(out)

    def _check_number(self, name, value, positive, nonnegative, lo, hi) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(name, value, "a number")
        try:
            x = float(value)
        except OverflowError:  # an integer beyond the float range (valid YAML, e.g. 10**400)
            raise self.error(name, value, "a finite number") from None
        if not math.isfinite(x):
            raise self.error(name, value, "a finite number")
        if positive and not x > 0.0:
            raise self.error(name, value, "a number > 0")
        if nonnegative and x < 0.0:
            raise self.error(name, value, "a number >= 0")
        if (lo is not None and x < lo) or (hi is not None and x > hi):
            raise self.error(name, value, f"a number in [{lo}, {hi}]")
        return x
