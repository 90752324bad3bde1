"""A bounded YAML reader for data files: every value with the line it starts on, and nothing a
hostile file can use to exhaust memory or time, or to raise anything but `YamlRefused`.

PyYAML's loaders expand aliases (a 487-byte "billion laughs" file grew to 3.5 GB), recurse once
per nesting level (RecursionError), construct any tag they know (`!!python/name` with the
unsafe loaders, `!!timestamp` that raises on a bad date) and turn a 400-digit integer into a
Python int that `float()` cannot take. This reader builds the tree itself from the parser's
events, with an explicit stack, and refuses:

- aliases (and so any expansion), merge keys (`<<`) and every explicit tag (`!foo`, `!!str`):
  data files need none of them;
- nesting deeper than MAX_DEPTH, more than MAX_NODES values in a file, more than one document;
- integers of MAX_INT_CHARS characters or more, or of magnitude 2**63 or more.

Plain scalars resolve as YAML 1.1 does in PyYAML's SafeLoader (null, booleans, integers,
floats), except timestamps, which stay text: no data file holds a date, and a bad one raised.
The events come from libyaml when PyYAML has it (an iterative parser, 10x faster) and from
PyYAML's own parser otherwise; both are iterative, so depth costs no recursion.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import yaml
from yaml import events as ev
from yaml.constructor import SafeConstructor
from yaml.resolver import Resolver

MAX_DEPTH = 32               # nested mappings/lists; a mission file needs 4, a .plan 5
MAX_NODES = 100_000          # values in one file; a 2000-item mission needs about 25,000
MAX_INT_CHARS = 40           # an integer written with more characters is refused unread
INT_LIMIT = 2 ** 63          # ... and one of this magnitude or more (no field needs it)

try:                         # libyaml's parser when PyYAML was built with it
    from yaml.cyaml import CParser as _Parser
except ImportError:          # pragma: no cover - depends on the PyYAML build
    _Parser = yaml.SafeLoader

_TAG = "tag:yaml.org,2002:"
_resolver = Resolver()
_constructor = SafeConstructor()
_KEY_TYPES = (str, int, float, bool, type(None))
_NO_KEY = object()


class Node(NamedTuple):
    """A value and the 1-based line it starts on; mappings and lists hold nodes."""
    value: Any
    line: int


class YamlRefused(ValueError):
    """The text is not YAML, or is YAML this reader refuses; `line` is 1-based."""

    def __init__(self, line: int, problem: str):
        super().__init__(problem)
        self.line = line
        self.problem = problem


def parse(text: str) -> Node | None:
    """The document's root node, or None for a text with no document (empty, comments)."""
    try:
        return _Builder(text).run()
    except yaml.YAMLError as exc:
        raise YamlRefused(_error_line(exc, text), "not valid YAML: " + _problem(exc)) from None


class _Builder:
    def __init__(self, text: str):
        self.text = text
        self.stack: list[list] = []        # [container, line, pending key, pending key's line]
        self.root: Node | None = None
        self.nodes = 0
        self.documents = 0

    def run(self) -> Node | None:
        parser = _Parser(self.text)
        try:
            while parser.check_event():
                self._event(parser.get_event())
        finally:
            parser.dispose()
        return self.root

    def _event(self, e) -> None:
        kind = type(e)
        if kind is ev.ScalarEvent:
            self._count(e)
            self._add(self._scalar(e), _line(e))
        elif kind is ev.MappingStartEvent or kind is ev.SequenceStartEvent:
            self._count(e)
            self._no_tag(e)
            if len(self.stack) >= MAX_DEPTH:
                raise YamlRefused(_line(e), f"nested more than {MAX_DEPTH} levels deep")
            container = {} if kind is ev.MappingStartEvent else []
            self.stack.append([container, _line(e), _NO_KEY, 0])
        elif kind is ev.MappingEndEvent or kind is ev.SequenceEndEvent:
            container, line, _, _ = self.stack.pop()
            self._add(container, line)
        elif kind is ev.AliasEvent:
            raise YamlRefused(_line(e), f"aliases (*{e.anchor}) are not allowed in data files: "
                                        "write the value out")
        elif kind is ev.DocumentStartEvent:
            self.documents += 1
            if self.documents > 1:
                raise YamlRefused(_line(e), "a data file holds one YAML document; found a second")

    def _count(self, e) -> None:
        self.nodes += 1
        if self.nodes > MAX_NODES:
            raise YamlRefused(_line(e), f"more than {MAX_NODES} values in one file")

    @staticmethod
    def _no_tag(e) -> None:
        tag = e.tag
        if tag is not None and tag != "!":
            shown = "!!" + tag[len(_TAG):] if tag.startswith(_TAG) else tag
            raise YamlRefused(_line(e), f"YAML tags are not allowed in data files (got {shown})")

    def _add(self, value, line: int) -> None:
        stack = self.stack
        if not stack:
            self.root = Node(value, line)
            return
        top = stack[-1]
        container = top[0]
        if type(container) is list:
            container.append(Node(value, line))
        elif top[2] is _NO_KEY:
            if not isinstance(value, _KEY_TYPES):
                raise YamlRefused(line, "a mapping key must be a plain value, not a list or mapping")
            top[2], top[3] = str(value), line
        else:
            key = top[2]
            if key in container:
                raise YamlRefused(top[3], f"{key}: duplicate key")
            container[key] = Node(value, line)
            top[2] = _NO_KEY

    def _scalar(self, e) -> Any:
        self._no_tag(e)
        value = e.value
        if e.tag == "!" or e.style or not e.implicit[0]:
            return value                                  # quoted or '!': text
        tag = _resolver.resolve(yaml.ScalarNode, value, (True, False))[len(_TAG):]
        if tag == "str" or tag == "timestamp" or tag == "value":
            return value
        if tag == "null":
            return None
        if tag == "bool":
            return _constructor.bool_values[value.lower()]
        if tag == "merge":
            raise YamlRefused(_line(e), "merge keys (<<) are not allowed in data files: write the keys out")
        node = yaml.ScalarNode(_TAG + tag, value)
        if tag == "int":
            if len(value) >= MAX_INT_CHARS:
                raise YamlRefused(_line(e), f"integer too large: {value[:20]}... ({len(value)} characters)")
            number = _constructor.construct_yaml_int(node)
            if abs(number) >= INT_LIMIT:
                raise YamlRefused(_line(e), f"integer too large: {value} (the limit is 2^63)")
            return number
        if tag == "float":
            try:
                return _constructor.construct_yaml_float(node)
            except (ValueError, OverflowError):
                raise YamlRefused(_line(e), f"not a number: {value[:40]!r}") from None
        return value                                      # pragma: no cover - every implicit tag is above


def _line(e) -> int:
    mark = e.start_mark
    return mark.line + 1 if mark is not None else 1


def _error_line(exc: yaml.YAMLError, text: str) -> int:
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    if mark is not None:
        return mark.line + 1
    position = getattr(exc, "position", None)          # a ReaderError: a character YAML forbids
    if isinstance(position, int):
        return text.count("\n", 0, position) + 1
    return 1


def _problem(exc: yaml.YAMLError) -> str:
    problem = getattr(exc, "problem", None) or getattr(exc, "reason", None)
    if not problem:
        problem = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return str(problem)
