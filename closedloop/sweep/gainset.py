"""Gain overrides: a gain preset with some fields set, addressed by dotted paths into the preset
file's structure (flightstack/control/presets/*.yaml):

    channels.x.wc: 2.0        # one channel's field (wc, w0, kp, kd, td_r, rate_max, ...)
    channels.xy.wc: 2.0       # x and y; also xyz (position) and rp (roll and pitch)
    smc.lambda: 0.5           # the SMC settings (smc.kappa, smc.x.c, ...)
    adaptive.sigma: 1.0
    att_ff_tau_s: 0.05

The result goes through the preset parser, so every range check of a preset file applies.
"""
from __future__ import annotations

import copy
import functools

import yaml

from flightstack.control.gains import PRESET_DIR, CascadeGains, parse_preset
from quadcommon.config import ConfigError, find_named, load_text, read_text

GROUPS = {"xy": ("x", "y"), "xyz": ("x", "y", "z"), "rp": ("roll", "pitch")}


@functools.lru_cache(maxsize=16)
def _preset_data(name: str) -> dict:
    return yaml.safe_load(read_text(find_named(name, PRESET_DIR, "gain preset")))


def _set(data: dict, path: str, value) -> None:
    parts = path.split(".")
    if parts[0] == "channels" and len(parts) == 3 and parts[1] in GROUPS:
        for ch in GROUPS[parts[1]]:
            _set(data, f"channels.{ch}.{parts[2]}", value)
        return
    node = data
    for i, p in enumerate(parts[:-1]):
        nxt = node.get(p)
        if nxt is None:
            nxt = node[p] = {}
        if not isinstance(nxt, dict):
            raise ConfigError(f"{'.'.join(parts[:i + 1])} is a value, not a section")
        node = nxt
    leaf = parts[-1]
    if parts[0] == "channels" and leaf == "wc":
        # a channel gives either wc or kp/kd: setting one form replaces the other
        node.pop("kp", None)
        node.pop("kd", None)
    elif parts[0] == "channels" and leaf in ("kp", "kd") and "wc" in node:
        bw = node.pop("wc")
        node.setdefault("kp", bw * bw)
        node.setdefault("kd", 2.0 * bw)
    node[leaf] = value


def build(preset: str, overrides: tuple[tuple[str, object], ...] = ()) -> CascadeGains:
    """The preset `preset` with `overrides` ((path, value) pairs) applied. ConfigError names the
    offending path."""
    return _build(preset, tuple(overrides))


def merged(preset: str, overrides) -> dict:
    """The preset file's data with the overrides applied (what a --gains file would hold)."""
    data = copy.deepcopy(_preset_data(preset))
    for path, value in overrides:
        if not path or any(not p for p in path.split(".")):
            raise ConfigError(f"{path!r} is not a dotted path such as channels.x.wc")
        _set(data, path, value)
    return data


@functools.lru_cache(maxsize=256)
def _build(preset: str, overrides: tuple) -> CascadeGains:
    data = merged(preset, overrides)
    try:
        return parse_preset(load_text(yaml.safe_dump(data, sort_keys=False), "gains"))
    except ConfigError as exc:
        # "gains:LINE: channels.x.wc: must be > 0, got -1" -> "channels.x.wc: must be > 0, got -1"
        text = str(exc)
        head, _, rest = text.partition(": ")
        raise ConfigError(rest if head.startswith("gains:") else text) from None
