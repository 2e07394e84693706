"""The parameter schema: each parameter once, with type, unit, description, validation and read_only.

The schema lives in ``config/schema/<section>.yaml``, one file per top-level section, nested like
the ``ros__parameters`` it describes (the spirit of generate_parameter_library).  A leaf is a
mapping with a ``type``::

    robot:
      mass:
        type: double        # bool | integer | double | string | integer_array | double_array | string_array
        unit: kg            # SI or the unit the name says; "1" dimensionless, "-" for names and flags
        description: Total mass m, the tip included.
        validation:         # optional; bounds and choices apply to each element of an array
          gt: 0.0           # gt / ge / lt / le
          one_of: [a, b]
          length: 9         # exact array length (min_length: N)
          not_empty: true   # strings
          increasing: true  # strictly increasing array
          custom: [inertia_spd]   # named rules of aphi_base.param_rules (cross-field checks)
        read_only: false    # only for parameters that may change while the node runs (default true)
        optional: true      # only inside a named map (below): the key may be left out

A subsection named ``"*"`` is a named map: ``world.surfaces."*".point`` stands for
``world.surfaces.NAME.point`` of any NAME (a template).  :meth:`Schema.instantiate` turns the
templates into one entry per NAME found among the given keys; every non-optional key of each NAME
must then be present.

Default values are not in the schema: they are the packaged ``config/*.yaml`` values.  The one
validator, :meth:`Schema.validate`, takes a flat ``{dotted name: value}`` mapping and raises
:class:`~aphi_base.errors.ConfigError` naming the source, the key, the value and the expectation;
it returns the values normalised (integers given for doubles become floats, arrays lists).
"""
from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence


from aphi_base.config_reader import config_dir, safe_load
from aphi_base.errors import ConfigError
from aphi_base.param_rules import RULES

TYPES = ("bool", "integer", "double", "string", "integer_array", "double_array", "string_array")
SCALAR_TYPES = ("bool", "integer", "double", "string")
_VALIDATION_KEYS = {"gt", "ge", "lt", "le", "one_of", "length", "min_length", "not_empty", "increasing", "custom"}
_ENTRY_KEYS = {"type", "unit", "description", "validation", "read_only", "optional"}
WILDCARD = "*"
"""The segment of a template name that stands for any NAME of a named map."""
INT64 = (-(2 ** 63), 2 ** 63 - 1)
SCHEMA_DIR_NAME = "schema"


@dataclass(frozen=True)
class Entry:
    """One parameter of the schema."""

    name: str
    """Dotted ROS parameter name (``robot.rotors.count``)."""
    type: str
    """One of :data:`TYPES`."""
    unit: str
    """Unit of the value (or of each element)."""
    description: str
    """One line: what it means, frame if any."""
    read_only: bool
    """False only for parameters that may change while the node runs."""
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    one_of: tuple | None = None
    length: int | None = None
    min_length: int | None = None
    not_empty: bool = False
    increasing: bool = False
    custom: tuple[str, ...] = ()
    optional: bool = False
    """Inside a named map only: the key may be absent."""

    @property
    def is_template(self) -> bool:
        """The name has a ``*`` segment (an entry of a named map)."""
        return WILDCARD in self.name.split(".")

    def matches(self, key: str) -> bool:
        """``key`` is this entry's name, or an instance of this template."""
        return _matches(self.name, key)

    @property
    def is_array(self) -> bool:
        return self.type.endswith("_array")

    @property
    def element_type(self) -> str:
        return self.type[:-len("_array")] if self.is_array else self.type

    # ------------------------------------------------------------------ checking
    def check(self, value: Any, source: str, key: str | None = None) -> Any:
        """``value`` checked against this entry (no custom rules); the normalised value.

        ``key`` names the value in the error (default: the entry's name)."""
        key = key or self.name
        if not self.is_array:
            return self._check_scalar(value, source, key)
        if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence):
            raise ConfigError(source, key, value, f"a list of {self._element_words()}")
        items = list(value)
        if self.length is not None and len(items) != self.length:
            raise ConfigError(source, key, value,
                              f"a list of exactly {self.length} {self._element_words()} (got {len(items)})")
        if self.min_length is not None and len(items) < self.min_length:
            what = "a non-empty list" if self.min_length == 1 else f"a list of at least {self.min_length}"
            raise ConfigError(source, key, value, f"{what} of {self._element_words()}")
        out = [self._check_scalar(x, source, f"{key}[{i}]") for i, x in enumerate(items)]
        if self.increasing and any(b <= a for a, b in zip(out, out[1:])):
            raise ConfigError(source, key, value, "strictly increasing times" if self.unit == "s"
                              else "strictly increasing values")
        return out

    def _element_words(self) -> str:
        return {"double": "numbers", "integer": "integers", "string": "strings", "bool": "booleans"}[self.element_type]

    def _check_scalar(self, value: Any, source: str, key: str) -> Any:
        t = self.element_type
        if t == "bool":
            if not isinstance(value, bool):
                raise ConfigError(source, key, value, "true or false")
            return value
        if t == "string":
            if not isinstance(value, str) or (self.not_empty and not value.strip()):
                raise ConfigError(source, key, value, "a non-empty string" if self.not_empty else "a string")
            if self.one_of is not None and value not in self.one_of:
                raise ConfigError(source, key, value, f"one of {sorted(self.one_of)}")
            return value
        if t == "integer":
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigError(source, key, value, "an integer")
            if not INT64[0] <= value <= INT64[1]:
                raise ConfigError(source, key, value, "an integer in the 64-bit range")
            x: Any = int(value)
        else:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(source, key, value, "a number")
            try:
                x = float(value)
            except OverflowError:  # an integer beyond the float range (valid YAML, e.g. 10**400)
                raise ConfigError(source, key, value, "a finite number") from None
            if not math.isfinite(x):
                raise ConfigError(source, key, value, "a finite number")
        if self.one_of is not None and x not in self.one_of:
            raise ConfigError(source, key, value, f"one of {list(self.one_of)}")
        if not self._in_bounds(x):
            raise ConfigError(source, key, value, f"{'an integer' if t == 'integer' else 'a number'} {self.bounds_text()}")
        return x

    def _in_bounds(self, x: float) -> bool:
        return ((self.gt is None or x > self.gt) and (self.ge is None or x >= self.ge)
                and (self.lt is None or x < self.lt) and (self.le is None or x <= self.le))

    # ------------------------------------------------------------------ describing
    @property
    def lower(self) -> tuple[float, bool] | None:
        """(bound, strict) of the lower bound, if any."""
        return (self.gt, True) if self.gt is not None else (self.ge, False) if self.ge is not None else None

    @property
    def upper(self) -> tuple[float, bool] | None:
        return (self.lt, True) if self.lt is not None else (self.le, False) if self.le is not None else None

    def bounds_text(self) -> str:
        """'> 0', '>= 0', 'in (0, 0.1]', ... ('' without bounds)."""
        lo, hi = self.lower, self.upper
        if lo and hi:
            return f"in {'(' if lo[1] else '['}{_num(lo[0])}, {_num(hi[0])}{')' if hi[1] else ']'}"
        if lo:
            return f"{'>' if lo[1] else '>='} {_num(lo[0])}"
        if hi:
            return f"{'<' if hi[1] else '<='} {_num(hi[0])}"
        return ""

    def range(self) -> tuple[float, float] | None:
        """The inclusive (from, to) range for a ROS descriptor: both bounds present, scalar numbers.

        Strict bounds are given inclusive (the integer next to it for integers; the bound itself for
        doubles): the validator enforces the strictness, ``constraints`` states it."""
        if self.type not in ("integer", "double") or not (self.lower and self.upper):
            return None
        (lo, lo_strict), (hi, hi_strict) = self.lower, self.upper
        if self.type == "integer":
            return (int(math.floor(lo)) + 1 if lo_strict else int(math.ceil(lo)),
                    int(math.ceil(hi)) - 1 if hi_strict else int(math.floor(hi)))
        return float(lo), float(hi)

    def constraints(self, keys: Iterable[str] | None = None) -> str:
        """Human text of every validation (the descriptor's ``additional_constraints``); with ``keys``
        (the parameters a node declares) only the custom rules that run on them."""
        parts = []
        each = "each element " if self.is_array else ""
        if self.is_array:
            if self.length is not None:
                parts.append(f"exactly {self.length} elements")
            elif self.min_length is not None:
                parts.append(f"at least {self.min_length} element{'s' if self.min_length > 1 else ''}")
        b = self.bounds_text()
        if self.element_type == "double":
            parts.append(f"{each}finite{', ' + b if b else ''}")
        elif self.element_type == "integer" and (b or self.one_of is None):
            parts.append(f"{each}an integer{' ' + b if b else ''}")
        elif self.element_type == "bool":
            parts.append("true or false")
        elif self.not_empty:
            parts.append(f"{each}a non-empty string")
        if self.one_of is not None:
            parts.append(f"{each}one of {list(self.one_of)}")
        if self.increasing:
            parts.append("strictly increasing")
        known = None if keys is None else set(keys)
        for name in self.custom:
            rule = RULES[name]
            if known is None or all(k in known for k in rule.keys):
                parts.append(rule.text)
        return "; ".join(parts)


def _num(x: float) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


class Schema:
    """Entries by dotted name, in file order; :meth:`validate` is the one validator."""

    def __init__(self, entries: Iterable[Entry], source: str = "schema", templates: Iterable[Entry] = ()) -> None:
        self.entries: dict[str, Entry] = {e.name: e for e in entries}
        self.source = source
        self.templates: tuple[Entry, ...] = tuple(templates)
        """The templates an instantiated schema came from (for :meth:`is_section`)."""
        self._selections: dict[tuple[str, ...], Schema] = {}
        """:meth:`select`'s answers by prefixes (a schema is not changed after it is built)."""
        self._instances: dict[tuple[str, str], Entry] = {}
        """:meth:`instantiate`'s entries by (template, concrete name)."""

    def __contains__(self, name: str) -> bool:
        return name in self.entries or self.template_of(name) is not None

    def __getitem__(self, name: str) -> Entry:
        return self.entries[name]

    def template_of(self, key: str) -> Entry | None:
        """The template entry ``key`` is an instance of (None if it is none's)."""
        for e in (*self.entries.values(), *self.templates):
            if e.is_template and e.matches(key):
                return e
        return None

    def instantiate(self, keys: Iterable[str], source: str = "") -> "Schema":
        """The concrete schema for the given ``keys``: every template replaced by one entry per NAME
        of its named map that the keys use (none if they use none); plain entries unchanged."""
        keys = list(keys)
        out: list[Entry] = []
        templates = list(self.templates)
        for e in self.entries.values():
            if not e.is_template:
                out.append(e)
                continue
            templates.append(e)
            for name in _instance_prefixes(e.name, keys):
                instance = self._instances.get((e.name, name))
                if instance is None:
                    instance = self._instances[(e.name, name)] = dataclasses.replace(e, name=name)
                out.append(instance)
        return Schema(out, self.source, templates)

    def __iter__(self):
        return iter(self.entries.values())

    def __len__(self) -> int:
        return len(self.entries)

    @property
    def sections(self) -> list[str]:
        """The top-level sections, in order."""
        return list(dict.fromkeys(n.split(".")[0] for n in self.entries))

    def select(self, prefixes: Iterable[str]) -> "Schema":
        """The entries named by the dotted ``prefixes`` (a section, a subsection or one key);
        ConfigError if a prefix selects nothing."""
        prefixes = tuple(prefixes)
        selection = self._selections.get(prefixes)
        if selection is None:
            selection = self._selections[prefixes] = self._select(prefixes)
        return selection

    def _select(self, prefixes: tuple[str, ...]) -> "Schema":
        chosen: dict[str, Entry] = {}
        for p in prefixes:
            hit = {n: e for n, e in self.entries.items() if _under(n, p)}
            if not hit:
                raise ConfigError(self.source, p, "<missing>", "a parameter or section of the schema")
            chosen.update(hit)
        ordered = [e for n, e in self.entries.items() if n in chosen]
        return Schema(ordered, self.source, [t for t in self.templates if any(_under(t.name, p) for p in prefixes)])

    def is_section(self, name: str) -> bool:
        """``name`` is a (sub)section holding entries, not a parameter."""
        return (any(n.startswith(name + ".") for n in self.entries)
                or any(_matches(t.name, name, prefix_only=True) and t.name.count(".") > name.count(".")
                       for t in self.templates))

    def validate(self, flat: Mapping[str, Any], source: str, *, partial: bool = False) -> dict:
        """Check a flat ``{dotted name: value}`` mapping; the normalised values, in schema order.

        Every entry must be present (unless ``partial``) and every key must be an entry; each
        value is checked against its entry, then each custom rule of the present entries runs
        once all the keys it reads are present.  Templates (named maps) are instantiated for the
        NAMEs the keys use (:meth:`instantiate`)."""
        if any(e.is_template for e in self.entries.values()):
            return self.instantiate(flat).validate(flat, source, partial=partial)
        for key in flat:
            if key not in self.entries:
                if self.is_section(key):
                    if isinstance(flat[key], Mapping) and not flat[key]:
                        continue  # an empty section: its keys are reported missing below
                    raise ConfigError(source, key, flat[key], "a mapping")
                section = key.split(".")[0]
                raise ConfigError(source, key, flat[key],
                                  f"a known parameter (no such key in the '{section}' section)")
        out: dict = {}
        for name, entry in self.entries.items():
            if name not in flat:
                if partial or entry.optional:
                    continue
                raise ConfigError(source, _missing_prefix(name, flat), "<missing>", "this key to be present")
            out[name] = entry.check(flat[name], source)
        self.check_rules(out, source)
        return out

    def check_rules(self, values: Mapping[str, Any], source: str) -> None:
        """Run the custom rules of the entries in ``values`` whose keys are all present."""
        done: set[str] = set()
        for name in values:
            for rule_name in self.entries[name].custom:
                if rule_name in done:
                    continue
                done.add(rule_name)
                rule = RULES[rule_name]
                if rule.check is not None and all(k in values for k in rule.keys):
                    rule.check(values, source)

    def check_value(self, name: str, value: Any, source: str, key: str | None = None) -> Any:
        """One value against entry ``name`` (no custom rules), named ``key`` in the error."""
        return self.entries[name].check(value, source, key)

    def section_values(self, params: Any, prefixes: Sequence[str], source: str) -> dict:
        """The flat, validated values under the dotted ``prefixes`` (sections, subsections or single
        parameters) of a nested ``ros__parameters`` mapping.

        Keys outside the prefixes are ignored; inside them, unknown and missing keys are errors."""
        if not isinstance(params, Mapping):
            raise ConfigError(source, "<top level>", params, "a mapping")
        flat: dict = {}
        for prefix in prefixes:
            node: Any = params
            parts = prefix.split(".")
            for i, part in enumerate(parts):
                if not isinstance(node, Mapping):
                    raise ConfigError(source, ".".join(parts[:i]), node, "a mapping")
                if part not in node:
                    raise ConfigError(source, ".".join(parts[:i + 1]), "<missing>", "this key to be present")
                node = node[part]
            if prefix in self.entries:
                flat[prefix] = node
            elif not isinstance(node, Mapping):
                raise ConfigError(source, prefix, node, "a mapping")
            else:
                flat.update(_flat_keeping_empty(node, prefix))
        return self.select(prefixes).validate(flat, source)


def _flat_keeping_empty(node: Mapping, prefix: str) -> dict:
    """``flatten`` under ``prefix``, except that an empty mapping where a parameter belongs is kept as
    that value (reported as a wrong type, not as a missing key)."""
    out: dict = {}
    for k, v in node.items():
        name = f"{prefix}.{k}"
        if isinstance(v, Mapping) and v:
            out.update(_flat_keeping_empty(v, name))
        else:
            out[name] = v
    return out


def _under(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".") or _matches(name, prefix, prefix_only=True)


def _matches(template: str, key: str, prefix_only: bool = False) -> bool:
    """``key`` equals ``template`` with each ``*`` segment one non-empty segment (``prefix_only``: ``key``
    may be a prefix of such a name)."""
    t, k = template.split("."), key.split(".")
    if len(k) > len(t) or (not prefix_only and len(k) != len(t)):
        return False
    return all(a == b or (a == WILDCARD and b != "") for a, b in zip(t, k))


def _instance_prefixes(template: str, keys: Iterable[str]) -> list[str]:
    """The concrete names of ``template`` for the NAMEs the ``keys`` use under its named map, in order."""
    t = template.split(".")
    star = t.index(WILDCARD)
    head = t[:star]
    names: list[str] = []
    for key in keys:
        k = key.split(".")
        if len(k) > star and k[:star] == head and k[star] not in names:
            names.append(k[star])
    return [".".join(head + [n] + t[star + 1:]) for n in names]


def _missing_prefix(name: str, flat: Mapping) -> str:
    """The shortest prefix of ``name`` under which ``flat`` has nothing (a whole missing section)."""
    parts = name.split(".")
    for i in range(1, len(parts) + 1):
        p = ".".join(parts[:i])
        if not any(_under(k, p) for k in flat):
            return p
    return name


# --------------------------------------------------------------------------- loading


def schema_dir() -> Path:
    """``config/schema`` of the package."""
    return config_dir() / SCHEMA_DIR_NAME


def load_schema(directory: str | os.PathLike | None = None) -> Schema:
    """Every ``<section>.yaml`` of the schema directory (cached per directory)."""
    return _load(str(Path(directory) if directory is not None else schema_dir()))


@lru_cache(maxsize=8)
def _load(directory: str) -> Schema:
    files = sorted(Path(directory).glob("*.yaml"))
    if not files:
        raise ConfigError(directory, "<schema>", "<missing>", "config/schema/<section>.yaml files")
    entries: list[Entry] = []
    for path in files:
        with open(path, encoding="utf-8") as fh:
            doc = safe_load(fh)
        if not isinstance(doc, Mapping) or list(doc) != [path.stem]:
            raise ConfigError(str(path), "<top level>", sorted(doc) if isinstance(doc, Mapping) else doc,
                              f"one section named like the file ({path.stem!r})")
        entries.extend(_entries(doc[path.stem], path.stem, str(path)))
    return Schema(entries, directory)


def _entries(node: Any, prefix: str, source: str) -> list[Entry]:
    if not isinstance(node, Mapping) or not node:
        raise ConfigError(source, prefix, node, "a mapping of parameters or subsections")
    if isinstance(node.get("type"), str):
        return [_entry(node, prefix, source)]
    out: list[Entry] = []
    for k, v in node.items():
        out.extend(_entries(v, f"{prefix}.{k}", source))
    return out


def _entry(d: Mapping, name: str, source: str) -> Entry:
    for k in d:
        if k not in _ENTRY_KEYS:
            raise ConfigError(source, f"{name}.{k}", d[k], f"one of {sorted(_ENTRY_KEYS)}")
    t = d["type"]
    if t not in TYPES:
        raise ConfigError(source, f"{name}.type", t, f"one of {list(TYPES)}")
    for k in ("unit", "description"):
        if not isinstance(d.get(k), (str, int, float)) or not str(d.get(k)).strip():
            raise ConfigError(source, f"{name}.{k}", d.get(k), "a non-empty string")
    ro = d.get("read_only", True)
    if not isinstance(ro, bool):
        raise ConfigError(source, f"{name}.read_only", ro, "true or false")
    optional = d.get("optional", False)
    if not isinstance(optional, bool) or (optional and WILDCARD not in name.split(".")):
        raise ConfigError(source, f"{name}.optional", optional, "true or false, and only inside a named map ('*')")
    v = d.get("validation") or {}
    if not isinstance(v, Mapping):
        raise ConfigError(source, f"{name}.validation", v, "a mapping")
    for k in v:
        if k not in _VALIDATION_KEYS:
            raise ConfigError(source, f"{name}.validation.{k}", v[k], f"one of {sorted(_VALIDATION_KEYS)}")
    custom = tuple(v.get("custom") or ())
    for c in custom:
        if c not in RULES:
            raise ConfigError(source, f"{name}.validation.custom", c, f"a rule of aphi_base.param_rules {sorted(RULES)}")
    one_of = v.get("one_of")
    return Entry(name=name, type=t, unit=str(d["unit"]), description=str(d["description"]).strip(), read_only=ro,
                 gt=v.get("gt"), ge=v.get("ge"), lt=v.get("lt"), le=v.get("le"),
                 one_of=tuple(one_of) if one_of is not None else None, length=v.get("length"),
                 min_length=v.get("min_length"), not_empty=bool(v.get("not_empty", False)),
                 increasing=bool(v.get("increasing", False)), custom=custom, optional=optional)


def section_values(params: Any, sections: Sequence[str] | str, source: str) -> dict:
    """:meth:`Schema.section_values` of the packaged schema (the loaders' entry point)."""
    if isinstance(sections, str):
        sections = (sections,)
    return load_schema().section_values(params, sections, source)
