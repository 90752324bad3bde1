"""Strict JSON with the line of every value, for files whose errors must name a line (QGC
.plan). The stdlib decoder cannot report the positions of values it accepted."""
from __future__ import annotations

import bisect
import json
import re
from json.decoder import scanstring
from json.scanner import NUMBER_RE
from typing import Any, NamedTuple

from quadcommon.config import ConfigError
from quadcommon.safeyaml import INT_LIMIT, MAX_DEPTH, MAX_INT_CHARS, MAX_NODES


class JsonNode(NamedTuple):
    """A JSON value and the 1-based line it starts on; objects and arrays hold nodes. Same
    shape (value, line) as config's YAML nodes, so quadcommon.config.Section reads them."""
    value: Any
    line: int


class JsonReader:
    """Strict JSON (what json.loads reads, without NaN/Infinity) keeping every value's line.

    The stdlib decoder cannot report positions of values it accepted, and the errors for a .plan
    must name the line; strings and numbers are scanned with the stdlib's own pieces. Bounded as
    the YAML reader is (quadcommon.safeyaml): nesting, number of values, size of integers."""
    _WS = re.compile(r"[ \t\n\r]*")

    def __init__(self, text: str, source: str):
        self.text = text
        self.source = source
        self._newlines = [m.start() for m in re.finditer("\n", text)]
        self._depth = 0
        self._nodes = 0

    def line(self, pos: int) -> int:
        return bisect.bisect_left(self._newlines, pos) + 1

    def fail(self, pos: int, problem: str) -> ConfigError:
        return ConfigError(f"{self.source}:{self.line(pos)}: not valid JSON: {problem}")

    def parse(self) -> JsonNode:
        node, pos = self._value(self._skip(0))
        pos = self._skip(pos)
        if pos != len(self.text):
            raise self.fail(pos, "extra data after the top-level value")
        return node

    def _skip(self, pos: int) -> int:
        return self._WS.match(self.text, pos).end()

    def _value(self, pos: int) -> tuple[JsonNode, int]:
        text, line = self.text, self.line(pos)
        self._nodes += 1
        if self._nodes > MAX_NODES:
            raise self.fail(pos, f"more than {MAX_NODES} values in one file")
        c = text[pos:pos + 1]
        if c == "{" or c == "[":
            if self._depth >= MAX_DEPTH:
                raise self.fail(pos, f"nested more than {MAX_DEPTH} levels deep")
            self._depth += 1
            node = self._object(pos + 1, line) if c == "{" else self._array(pos + 1, line)
            self._depth -= 1
            return node
        if c == '"':
            s, end = self._string(pos)
            return JsonNode(s, line), end
        for word, value in (("null", None), ("true", True), ("false", False)):
            if text.startswith(word, pos):
                return JsonNode(value, line), pos + len(word)
        m = NUMBER_RE.match(text, pos)
        if m:
            integer, frac, exp = m.groups()
            if frac or exp:
                value = float(m.group())
            elif len(integer) >= MAX_INT_CHARS or abs(value := int(integer)) >= INT_LIMIT:
                raise self.fail(pos, f"integer too large: {integer[:20]}... (the limit is 2^63)")
            return JsonNode(value, line), m.end()
        raise self.fail(pos, f"unexpected character {c!r}" if c else "unexpected end of file")

    def _string(self, pos: int) -> tuple[str, int]:
        try:
            return scanstring(self.text, pos + 1, True)
        except json.JSONDecodeError as exc:
            raise self.fail(exc.pos, exc.msg) from None

    def _object(self, pos: int, line: int) -> tuple[JsonNode, int]:
        out: dict[str, JsonNode] = {}
        pos = self._skip(pos)
        if self.text.startswith("}", pos):
            return JsonNode(out, line), pos + 1
        while True:
            if not self.text.startswith('"', pos):
                raise self.fail(pos, "expected a quoted key")
            key_line = self.line(pos)
            key, pos = self._string(pos)
            pos = self._skip(pos)
            if not self.text.startswith(":", pos):
                raise self.fail(pos, "expected ':'")
            node, pos = self._value(self._skip(pos + 1))
            if key in out:
                raise ConfigError(f"{self.source}:{key_line}: {key}: duplicate key")
            out[key] = node
            pos = self._skip(pos)
            if self.text.startswith(",", pos):
                pos = self._skip(pos + 1)
            elif self.text.startswith("}", pos):
                return JsonNode(out, line), pos + 1
            else:
                raise self.fail(pos, "expected ',' or '}'")

    def _array(self, pos: int, line: int) -> tuple[JsonNode, int]:
        out: list[JsonNode] = []
        pos = self._skip(pos)
        if self.text.startswith("]", pos):
            return JsonNode(out, line), pos + 1
        while True:
            node, pos = self._value(pos)
            out.append(node)
            pos = self._skip(pos)
            if self.text.startswith(",", pos):
                pos = self._skip(pos + 1)
            elif self.text.startswith("]", pos):
                return JsonNode(out, line), pos + 1
            else:
                raise self.fail(pos, "expected ',' or ']'")
