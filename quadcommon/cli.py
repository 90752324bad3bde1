"""Command-line parsing with one-line errors: wrong arguments exit with code 2 and a single line
`prog: error: ... (see --help)`, never a traceback or a usage dump."""
from __future__ import annotations

import argparse
import sys


class Parser(argparse.ArgumentParser):
    def error(self, message: str):  # noqa: D401 - argparse API
        sys.stderr.write(f"{self.prog}: error: {message} (see --help)\n")
        raise SystemExit(2)


def fail(prog: str, message: str, code: int = 2):
    """Exit with a one-line error (code 2 for bad arguments or input files)."""
    sys.stderr.write(f"{prog}: error: {message}\n")
    raise SystemExit(code)


def positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (v > 0.0 and v != float("inf")):
        raise argparse.ArgumentTypeError(f"expected a positive finite number, got {text!r}")
    return v


def port(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a port number, got {text!r}") from None
    if not 0 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"port must be in 0..65535, got {v}")
    return v


def speed(text: str) -> str:
    """--speed: 'max' or a positive finite number (kept as text, as the plant parses it)."""
    if text == "max":
        return text
    positive_float(text)
    return text
