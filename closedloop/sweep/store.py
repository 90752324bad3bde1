"""Sweep results on disk: one JSON object per line in DIR/results.jsonl, appended as runs finish.

Each record is keyed by its run's content key (closedloop.sweep.spec.content_key of its resolved
parameters), so a sweep resumes by skipping the keys already there, and a finished sweep re-run
does nothing. A line torn by a kill mid-write is ignored (and that run flown again). The file is
shared by every spec written to the same DIR: a record is reused by any spec that resolves to
the same parameters.
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

RESULTS = "results.jsonl"


def code_fingerprint() -> str:
    """A hash of the source files that decide a run's outcome (recorded with every result, and
    compared on resume: results flown by other code are reported, not silently mixed)."""
    root = Path(__file__).resolve().parents[2]
    h = hashlib.sha256()
    files = [p for pkg in ("flightstack", "sitl", "quadcommon") for p in (root / pkg).rglob("*")
             if p.suffix in (".py", ".yaml")]
    files += [root / "closedloop" / f for f in ("runner.py", "cases.py", "metrics.py")]
    files += [root / "closedloop" / "sweep" / f for f in ("worker.py", "axes.py", "gainset.py", "sitlrun.py")]
    for p in sorted(files):
        h.update(p.relative_to(root).as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:12]


class Store:
    def __init__(self, out_dir: str | Path):
        self.dir = Path(out_dir)
        self.path = self.dir / RESULTS
        self.records: dict[str, dict] = {}
        self.torn = 0
        self._fh = None
        self._load()

    def _load(self) -> None:
        if not self.path.exists():
            return
        with self.path.open("rb") as f:
            data = f.read()
        for line in data.split(b"\n"):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
                key = rec["key"]
            except (ValueError, KeyError, TypeError):
                self.torn += 1
                continue
            self.records[key] = rec
        if data and not data.endswith(b"\n"):
            # a torn last line: end it, so the next record starts on a line of its own
            with self.path.open("ab") as f:
                f.write(b"\n")

    def __contains__(self, key: str) -> bool:
        return key in self.records

    def get(self, key: str) -> dict | None:
        return self.records.get(key)

    def open(self) -> "Store":
        self.dir.mkdir(parents=True, exist_ok=True)
        self._fh = self.path.open("a", encoding="utf-8")
        return self

    def append(self, records: list[dict]) -> None:
        """Write records (one batch) and flush them to the OS, so a kill loses at most the batch
        in flight."""
        if self._fh is None:
            self.open()
        for rec in records:
            self._fh.write(json.dumps(rec, sort_keys=True, separators=(",", ":")) + "\n")
            self.records[rec["key"]] = rec
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None
