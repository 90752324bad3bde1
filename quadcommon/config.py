"""Reading YAML data files with errors that name the file, the field and the line.

A `Section` wraps one mapping of a loaded file. Its getters check type and range and raise
`ConfigError` with a one-line message such as::

    airframes/iris.yaml:4: mass_kg: must be > 0, got -1.5
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Iterable

from quadcommon import safeyaml
from quadcommon.safeyaml import Node


class ConfigError(ValueError):
    """A data or configuration file (or value) is unusable; the message says where and why."""


_Node = Node                 # (value, 1-based line); the JSON reader's nodes have the same shape

MAX_FILE_BYTES = 4 << 20     # a data file larger than this is refused unread (a 2000-item .plan is 1 MB)


def load_text(text: str, source: str) -> "Section":
    """Parse YAML text into a root `Section`; `source` names it in messages. The reader is
    quadcommon.safeyaml's: bounded in depth, size and values, with no aliases or tags."""
    try:
        root = safeyaml.parse(text)
    except safeyaml.YamlRefused as exc:
        raise ConfigError(f"{source}:{exc.line}: {exc.problem}") from None
    if root is None:
        raise ConfigError(f"{source}:1: file is empty")
    if not isinstance(root.value, dict):
        raise ConfigError(f"{source}:{root.line}: expected a mapping of keys at the top level")
    return Section(root.value, source, "", root.line)


def read_text(path: str | Path) -> str:
    """A data file's text; ConfigError (naming the file, and the line where that means
    something) if it cannot be read, is larger than MAX_FILE_BYTES or is not UTF-8."""
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror}") from None
    if len(data) > MAX_FILE_BYTES:
        raise ConfigError(f"{path}:1: file is too large: data files have at most {MAX_FILE_BYTES} bytes")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise ConfigError(f"{path}:{line}: not a UTF-8 text file (byte 0x{data[exc.start]:02x} "
                          f"at offset {exc.start})") from None


def load_file(path: str | Path) -> "Section":
    return load_text(read_text(path), str(path))


def find_named(name_or_path: str, folder: Path, kind: str) -> Path:
    """The file for a built-in `name` in `folder` (name.yaml), or `name_or_path` itself when it
    is a path; ConfigError listing the built-in names when neither exists."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") or path.exists():
        return path
    builtin = folder / f"{name_or_path}.yaml"
    if not builtin.exists():
        names = ", ".join(sorted(p.stem for p in folder.glob("*.yaml")))
        raise ConfigError(f"unknown {kind} {name_or_path!r}; expected one of {names} or a path to a .yaml file")
    return builtin


_MISSING = object()


class Section:
    """One mapping from a data file, with checked getters. Unused keys can be reported."""

    def __init__(self, data: dict[str, _Node], source: str, prefix: str, line: int):
        self._data = data
        self.source = source
        self.prefix = prefix
        self.line = line
        self._used: set[str] = set()

    # -- error helpers -------------------------------------------------------------------
    def _name(self, key: str) -> str:
        return f"{self.prefix}{key}"

    def error(self, key: str, problem: str) -> ConfigError:
        node = self._data.get(key)
        line = node.line if node is not None else self.line
        return ConfigError(f"{self.source}:{line}: {self._name(key)}: {problem}")

    def keys(self) -> list[str]:
        return list(self._data)

    def has(self, key: str) -> bool:
        return key in self._data

    def line_of(self, key: str) -> int:
        """The line of `key`'s value (the section's own line if the key is absent)."""
        node = self._data.get(key)
        return node.line if node is not None else self.line

    def raw(self, key: str, default: Any = _MISSING) -> Any:
        if key not in self._data:
            if default is _MISSING:
                raise self.error(key, "missing required key")
            return default
        self._used.add(key)
        return _strip(self._data[key].value)

    # -- typed getters ------------------------------------------------------------------
    def number(self, key: str, default: Any = _MISSING, *, lo: float | None = None,
               hi: float | None = None, lo_open: bool = False, allow_inf: bool = False) -> float:
        value = self.raw(key, default)
        return check_number(value, lambda p: self.error(key, p), lo=lo, hi=hi,
                            lo_open=lo_open, allow_inf=allow_inf)

    def integer(self, key: str, default: Any = _MISSING, *, lo: int | None = None,
                hi: int | None = None) -> int:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"must be an integer, got {show(value)}")
        if lo is not None and value < lo:
            raise self.error(key, f"must be >= {lo}, got {value}")
        if hi is not None and value > hi:
            raise self.error(key, f"must be <= {hi}, got {value}")
        return value

    def string(self, key: str, default: Any = _MISSING, *, choices: Iterable[str] | None = None) -> str:
        value = self.raw(key, default)
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, got {show(value)}")
        if choices is not None:
            choices = list(choices)
            if value not in choices:
                raise self.error(key, f"unknown name {show(value)}; expected one of {', '.join(choices)}")
        return value

    def boolean(self, key: str, default: Any = _MISSING) -> bool:
        value = self.raw(key, default)
        if not isinstance(value, bool):
            raise self.error(key, f"must be true or false, got {show(value)}")
        return value

    def vector(self, key: str, n: int, default: Any = _MISSING, **limits: Any) -> tuple[float, ...]:
        value = self.raw(key, default)
        if not isinstance(value, (list, tuple)) or len(value) != n:
            raise self.error(key, f"must be a list of {n} numbers, got {show(value)}")
        return tuple(check_number(v, lambda p: self.error(key, p), **limits) for v in value)

    def section(self, key: str, default: Any = _MISSING) -> "Section":
        if key not in self._data:
            if default is _MISSING:
                raise self.error(key, "missing required section")
            return Section({}, self.source, f"{self._name(key)}.", self.line)
        node = self._data[key]
        self._used.add(key)
        if not isinstance(node.value, dict):
            raise self.error(key, "must be a mapping of keys")
        return Section(node.value, self.source, f"{self._name(key)}.", node.line)

    def sections(self, key: str) -> list["Section"]:
        """A list of mappings under `key`."""
        if key not in self._data:
            raise self.error(key, "missing required list")
        node = self._data[key]
        self._used.add(key)
        if not isinstance(node.value, list):
            raise self.error(key, "must be a list")
        out = []
        for i, item in enumerate(node.value):
            if not isinstance(item.value, dict):
                raise ConfigError(f"{self.source}:{item.line}: {self._name(key)}[{i}]: must be a mapping of keys")
            out.append(Section(item.value, self.source, f"{self._name(key)}[{i}].", item.line))
        return out

    def items(self, key: str) -> list[tuple[Any, int]]:
        """The entries of a list under `key`, each as (value, line): mappings as `Section`s
        (prefix `key[i].`), anything else as its plain value."""
        if key not in self._data:
            raise self.error(key, "missing required list")
        node = self._data[key]
        self._used.add(key)
        if not isinstance(node.value, list):
            raise self.error(key, "must be a list")
        return [(Section(item.value, self.source, f"{self._name(key)}[{i}].", item.line)
                 if isinstance(item.value, dict) else _strip(item.value), item.line)
                for i, item in enumerate(node.value)]

    def allow_only(self, *allowed: str) -> None:
        """Raise for the first key not in `allowed`, suggesting the closest known key. Call it
        before the getters, so that a typo reads as a typo and not as a missing key."""
        import difflib
        for key in self._data:
            if key not in allowed:
                near = difflib.get_close_matches(key, allowed, n=1)
                hint = f" (did you mean {near[0]}?)" if near else f"; expected {', '.join(allowed)}"
                raise self.error(key, f"unknown key{hint}")

    def reject_unknown(self) -> None:
        """Raise for the first key that no getter asked for (catches typos such as `mas_kg`)."""
        for key in self._data:
            if key not in self._used:
                raise self.error(key, "unknown key")


def show(value: Any, limit: int = 60) -> str:
    """repr(value) cut to `limit` characters, for messages about values from files."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _strip(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _strip(v.value) for k, v in value.items()}
    if isinstance(value, list):
        return [_strip(v.value) for v in value]
    return value


def check_number(value: Any, err, *, lo: float | None = None, hi: float | None = None,
                 lo_open: bool = False, allow_inf: bool = False) -> float:
    """Check that `value` is a real number in range; `err(problem)` builds the exception."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        if isinstance(value, str) and value.strip().lower() in ("nan", ".nan"):
            raise err("must be a finite number, got NaN")
        raise err(f"must be a number, got {show(value)}")
    try:
        value = float(value)
    except OverflowError:
        raise err(f"must be a finite number, got an integer of {len(str(value))} digits") from None
    if math.isnan(value):
        raise err("must be a finite number, got NaN")
    if math.isinf(value) and not allow_inf:
        raise err(f"must be a finite number, got {value}")
    if lo is not None and (value <= lo if lo_open else value < lo):
        raise err(f"must be {'>' if lo_open else '>='} {lo:g}, got {value:g}")
    if hi is not None and value > hi:
        raise err(f"must be <= {hi:g}, got {value:g}")
    return value
