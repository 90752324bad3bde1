"""A seeded fuzz campaign against a flight controller's GCS link (issue 9): well-formed MAVLink 2
frames of every message type of the common dialect with hostile field values (NaN, +-Inf,
extremes of every integer type, random enums, random text), and every MAV_CMD with hostile
parameter patterns over COMMAND_LONG and COMMAND_INT.

Frames are "well-formed": every value fits its field, so pymavlink packs them and the vehicle
decodes them; what is hostile is what they say. Most are addressed to the vehicle (system 1,
component 1, or broadcast), so that they reach its handlers.

Three paths that change the vehicle legitimately are fuzzed only with values that must be
refused, so that the campaign's checks (no self-arming, the mission intact) mean something:
arming (MAV_CMD_COMPONENT_ARM_DISARM with param1 = 1, MAV_CMD_MISSION_START with an item that
exists or none) and replacing the mission (MISSION_COUNT of at most 2000 items, or
MISSION_CLEAR_ALL, of the flight-plan type). Everything else is fair game.

`campaign()` sends the frames in windows: after every WINDOW datagrams it sends a TIMESYNC with
a unique marker and waits for the vehicle's answer, so no datagram is lost to a full socket
buffer and the count of frames sent is the count the vehicle handled.

    python -m groundstation.fuzz --port PORT [--frames 200000] [--seed 1]
"""
from __future__ import annotations

import math
import os
import random
import select
import socket
import struct
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

M = mavlink
WINDOW = 40                      # datagrams between probes
PROBE_RESEND_S = 0.5             # a probe unanswered this long is sent again
DATAGRAM_BYTES = 1200            # frames are packed into datagrams up to about this size
F32_MAX = 3.4028234663852886e38

HOSTILE_FLOATS = (math.nan, math.inf, -math.inf, 0.0, -0.0, 1.0, -1.0, F32_MAX, -F32_MAX, 1e-45, 1e30, -1e30,
                  2.2e6, 65535.0, 2147483648.0, 21196.0)
INT_RANGES = {"int8_t": (-128, 127), "uint8_t": (0, 255), "int16_t": (-32768, 32767), "uint16_t": (0, 65535),
              "int32_t": (-2 ** 31, 2 ** 31 - 1), "uint32_t": (0, 2 ** 32 - 1),
              "int64_t": (-2 ** 63, 2 ** 63 - 1), "uint64_t": (0, 2 ** 64 - 1)}
COMMANDS = sorted(k for k in M.enums["MAV_CMD"] if M.enums["MAV_CMD"][k].name != "MAV_CMD_ENUM_END")
ARM, MISSION_START = M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_MISSION_START
MISSION_LIMIT = 2000


def _float(rng: random.Random) -> float:
    r = rng.random()
    if r < 0.6:
        return rng.choice(HOSTILE_FLOATS)
    if r < 0.8:
        return rng.uniform(-1e6, 1e6)
    return rng.gauss(0.0, 10.0)


def _int(rng: random.Random, kind: str, enum: str | None) -> int:
    lo, hi = INT_RANGES[kind]
    r = rng.random()
    if enum is not None and r < 0.4:
        values = [v for v in M.enums[enum] if lo <= v <= hi]
        if values:
            return rng.choice(values)
    if r < 0.7:
        return rng.choice([v for v in (lo, hi, 0, 1, -1, hi - 1, lo + 1) if lo <= v <= hi])
    return rng.randint(lo, hi)


def _value(rng, name: str, kind: str, length: int, enum: str | None, param_names):
    if name == "target_system":
        return rng.choices([1, 0, rng.randint(0, 255)], [0.75, 0.15, 0.10])[0]
    if name == "target_component":
        return rng.choices([1, 0, rng.randint(0, 255)], [0.75, 0.15, 0.10])[0]
    if kind == "char":
        if name == "param_id" and rng.random() < 0.6:
            return rng.choice(param_names).encode()
        n = rng.randint(0, max(length, 1))
        return bytes(rng.choice((0, 1, 0x7F, 0xFF, 0x41, 0x25, rng.randint(0, 255))) for _ in range(n))
    one = (lambda: _float(rng)) if kind in ("float", "double") else (lambda: _int(rng, kind, enum))
    if length:
        return [one() for _ in range(length)]
    return one()


def _defuse(cls, values: dict, rng: random.Random) -> None:
    """Keep the frame hostile but unable to arm the vehicle or replace its mission."""
    name = cls.msgname
    if name in ("COMMAND_LONG", "COMMAND_INT"):
        _defuse_command(values)
    elif name == "MISSION_COUNT" and values.get("mission_type", 0) == 0:
        values["count"] = rng.choice((MISSION_LIMIT + 1, 65535, rng.randint(MISSION_LIMIT + 1, 65535)))
    elif name == "MISSION_CLEAR_ALL" and values.get("mission_type", 0) in (0, 255):
        values["mission_type"] = rng.choice((1, 2, 3, 254))


def _defuse_command(values: dict) -> None:
    p1 = values["param1"]
    if values["command"] == ARM and math.isfinite(p1) and round(p1) == 1:
        values["param1"] = 0.0                 # a disarm (of a disarmed vehicle) instead
    elif values["command"] == MISSION_START:
        values["param1"] = 1e6                 # no such item: refused


def message_frames(rng: random.Random, n: int, mav, param_names, types=None) -> list[bytes]:
    """n frames, cycling through every message type of the dialect; `types` (a dict) counts
    the frames of each."""
    classes = sorted(M.mavlink_map.values(), key=lambda c: c.id)
    types = {} if types is None else types
    out = []
    while len(out) < n:
        for cls in classes:
            if len(out) >= n:
                break
            enums = getattr(cls, "fieldenums_by_name", {}) or {}
            lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))   # in wire order
            values = {f: _value(rng, f, t, lengths[f], enums.get(f), param_names)
                      for f, t in zip(cls.fieldnames, cls.fieldtypes)}
            _defuse(cls, values, rng)
            try:
                out.append(cls(**values).pack(mav))
            except (struct.error, OverflowError, ValueError, TypeError):
                continue                       # not well-formed after all: not part of the campaign
            types[cls.msgname] = types.get(cls.msgname, 0) + 1
    return out


def _patterns(rng: random.Random):
    """The 12 hostile parameter patterns: seven floats and COMMAND_INT's integer x, y."""
    i32 = INT_RANGES["int32_t"]
    mixed = lambda: [_float(rng) for _ in range(7)]
    return [
        ([math.nan] * 7, 0, 0), ([0.0] * 7, 0, 0), ([math.inf] * 7, i32[1], i32[1]),
        ([-math.inf] * 7, i32[0], i32[0]), ([F32_MAX] * 7, i32[1], i32[0]), ([-F32_MAX] * 7, i32[0], i32[1]),
        ([1.0] * 7, 1, 1), ([-1.0] * 7, -1, -1),
        ([rng.uniform(-1e6, 1e6) for _ in range(7)], rng.randint(*i32), rng.randint(*i32)),
        (mixed(), rng.randint(*i32), rng.randint(*i32)),
        ([math.nan] * 4 + [1e30, -1e30, 2.2e6], 900_000_000, -1_900_000_000),
        (mixed(), rng.choice(i32), rng.choice(i32)),
    ]


def command_frames(rng: random.Random, mav) -> list[bytes]:
    """Every MAV_CMD x 12 patterns, as COMMAND_LONG and as COMMAND_INT (in a random frame)."""
    out = []
    frames = sorted(M.enums["MAV_FRAME"])
    for cmd in COMMANDS:
        for params, x, y in _patterns(rng):
            v = dict(zip(("param1", "param2", "param3", "param4", "param5", "param6", "param7"), params))
            v["command"] = cmd
            _defuse_command(v)
            out.append(M.MAVLink_command_long_message(1, 1, cmd, rng.randint(0, 255), v["param1"], v["param2"],
                                                      v["param3"], v["param4"], v["param5"], v["param6"],
                                                      v["param7"]).pack(mav))
            out.append(M.MAVLink_command_int_message(1, 1, rng.choice(frames), cmd, rng.randint(0, 255),
                                                     rng.randint(0, 255), v["param1"], v["param2"], v["param3"],
                                                     v["param4"], x, y, v["param7"]).pack(mav))
    return out


def datagrams(frames: list[bytes], rng: random.Random) -> list[bytes]:
    """The frames packed into datagrams (several frames to a datagram, as a radio bridge sends)."""
    out, cur = [], b""
    for f in frames:
        if cur and (len(cur) + len(f) > DATAGRAM_BYTES or rng.random() < 0.2):
            out.append(cur)
            cur = b""
        cur += f
    if cur:
        out.append(cur)
    return out


def build(seed: int, n_messages: int, param_names=("MPC_XY_CRUISE",), types=None) -> tuple[list[bytes], int]:
    """(datagrams, frame count): n_messages message frames and every command pattern, shuffled;
    `types` (a dict) counts the message frames by type."""
    rng = random.Random(seed)
    mav = M.MAVLink(None, srcSystem=rng.choice((255, 254, 200)), srcComponent=190)
    frames = message_frames(rng, n_messages, mav, list(param_names), types) + command_frames(rng, mav)
    rng.shuffle(frames)
    return datagrams(frames, rng), len(frames)


def campaign(addr, grams: list[bytes], timeout_s: float = 10.0) -> dict:
    """Send the datagrams to `addr` in probed windows; returns counts and the wall time. Raises
    TimeoutError if the vehicle stops answering probes."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    sock.setblocking(False)
    mav = M.MAVLink(None, srcSystem=250, srcComponent=190)
    rng = random.Random(len(grams))
    t0 = time.monotonic()
    probes = 0
    received = 0
    try:
        for start in range(0, len(grams), WINDOW):
            for g in grams[start:start + WINDOW]:
                sock.sendto(g, addr)
            marker = rng.getrandbits(62) | (1 << 62)     # a non-zero top byte: MAVLink 2 never truncates it
            probe = M.MAVLink_timesync_message(0, marker).pack(mav)
            needle = struct.pack("<q", marker)
            deadline = time.monotonic() + timeout_s
            resend = 0.0
            while True:
                now = time.monotonic()
                if now >= deadline:
                    raise TimeoutError(f"no answer to probe {probes} within {timeout_s:g} s "
                                       f"({start} of {len(grams)} datagrams sent)")
                if now >= resend:      # the answer may drown in telemetry the campaign asked for
                    sock.sendto(probe, addr)
                    resend = now + PROBE_RESEND_S
                r, _, _ = select.select([sock], [], [], min(deadline, resend) - now)
                found = False
                while r:
                    try:
                        data = sock.recv(65535)
                    except BlockingIOError:
                        break
                    received += 1
                    found = found or needle in data
                if found:
                    break
            probes += 1
    finally:
        sock.close()
    return {"datagrams": len(grams), "probes": probes, "answers": received, "wall_s": time.monotonic() - t0}


def main(argv=None) -> int:
    from quadcommon.cli import Parser
    p = Parser(prog="python -m groundstation.fuzz", description="Fuzz a flight controller's GCS link.")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, required=True, help="a UDP port of the vehicle's GCS link")
    p.add_argument("--frames", type=int, default=200_000, help="message frames (default 200000), "
                   "plus every command x 12 patterns")
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args(argv)
    grams, n = build(args.seed, args.frames)
    stats = campaign((args.host, args.port), grams)
    print(f"{n} frames in {stats['datagrams']} datagrams, {stats['wall_s']:.1f} s; "
          f"{stats['probes']} probes answered")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
