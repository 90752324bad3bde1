"""The parameter file (`--params FILE`): loaded at start, written on every change, and the
MAV_CMD_PREFLIGHT_STORAGE operations. Process-edge I/O, kept out of the registry.

A write goes to FILE.tmp and is renamed over FILE, so a kill mid-write leaves the old file or
the new one, never half of one; a stale FILE.tmp from such a kill is removed at start. A file
that lists no parameters (only comments, or empty) means every parameter at its default.
"""
from __future__ import annotations

import os
from pathlib import Path

from quadcommon.config import ConfigError, load_text, read_text
from flightstack.events import ACCEPTED, Reply, Result
from flightstack.params import ParamRegistry


class ParamFile:
    def __init__(self, registry: ParamRegistry, path: str | Path | None):
        """Checks the file's folder and loads the file if it exists; raises ConfigError."""
        self.reg = registry
        self.path = Path(path) if path is not None else None
        if self.path is None:
            return
        folder = self.path.parent
        if not folder.is_dir():
            raise ConfigError(f"{self.path}: cannot keep parameters there: folder {folder} does not exist")
        if self.path.is_dir():
            raise ConfigError(f"{self.path}: is a folder, not a parameter file")
        tmp = self._tmp()
        if tmp.exists():
            try:
                tmp.unlink()
            except OSError as exc:
                raise ConfigError(f"{tmp}: cannot remove a stale temporary file: {exc.strerror}") from None
        if self.path.exists():
            self.load()

    def _tmp(self) -> Path:
        return self.path.with_suffix(self.path.suffix + ".tmp")

    def load(self) -> None:
        text = read_text(self.path)
        if not _has_entries(text):
            return
        self.reg.load(load_text(text, str(self.path)))

    def save(self) -> str | None:
        """Write the values in force; returns why it failed, or None."""
        if self.path is None:
            return None
        tmp = self._tmp()
        try:
            tmp.write_text(self.reg.to_yaml())
            os.replace(tmp, self.path)
        except OSError as exc:
            return f"Parameters not saved to {self.path}: {exc.strerror}"
        return None

    def command(self, op: int) -> Reply:
        """MAV_CMD_PREFLIGHT_STORAGE param1: 0 read from file, 1 write to file, 2 defaults."""
        if op == 2:
            self.reg.reset_defaults()
            why = self.save()
            return Reply(Result.FAILED, why) if why else ACCEPTED
        if self.path is None:
            return Reply(Result.FAILED, "No parameter file: start the flight controller with --params FILE")
        if op == 1:
            why = self.save()
            return Reply(Result.FAILED, why) if why else ACCEPTED
        if op == 0:
            try:
                if self.path.exists():
                    self.load()
            except ConfigError as exc:
                return Reply(Result.FAILED, f"Parameter storage failed: {exc}")
            return ACCEPTED
        return Reply(Result.DENIED, f"Preflight storage: unknown param1 {op}")


def _has_entries(text: str) -> bool:
    """Whether a YAML text holds anything but comments and blank lines."""
    for line in text.splitlines():
        s = line.strip()
        if s and not s.startswith("#") and s != "---":
            return True
    return False
