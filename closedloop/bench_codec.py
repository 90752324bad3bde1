"""Cost of the sim link's MAVLink codec: quadcommon.fastmav against pymavlink's generic path.

    python -m closedloop.bench_codec

Per message: us per encode (fast: `FastEncoder.encode`; pymavlink: `pack` of a message object
built beforehand, which leaves out the cost of building it) and per decode of one frame (fast:
`FastDecoder.decode`; pymavlink: `MAVLink.parse_buffer`). Then one lockstep step's datagrams:
the plant's (HIL_GPS, HIL_STATE_QUATERNION, LOCAL_POSITION_NED, HIL_SENSOR) and the flight
controller's answer (HIL_ACTUATOR_CONTROLS). Figures are printed, not asserted: they depend on
the machine and on what else runs on it (the minimum of several repeats is taken).
"""
from __future__ import annotations

import sys
import timeit

from pymavlink.dialects.v20 import common as mavlink

from quadcommon.fastmav import FastDecoder, FastEncoder

SIM_LINK = [mavlink.MAVLINK_MSG_ID_HIL_SENSOR, mavlink.MAVLINK_MSG_ID_HIL_GPS,
            mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
            mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS, mavlink.MAVLINK_MSG_ID_HEARTBEAT,
            mavlink.MAVLINK_MSG_ID_COMMAND_LONG, mavlink.MAVLINK_MSG_ID_COMMAND_ACK]
# one step's plant datagram, in its order (docs/sim-link.md)
PLANT_STEP = [mavlink.MAVLINK_MSG_ID_HIL_GPS, mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION,
              mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_HIL_SENSOR]


def sample_values(cls) -> tuple:
    """Non-zero values of the right type for every field (constructor order): full-length
    payloads, the worst case for both codecs."""
    out = []
    for i, ftype in enumerate(cls.fieldtypes):
        scalar = 0.25 + i if ftype in ("float", "double") else 1 + i
        count = cls.array_lengths[cls.orders[i]]
        out.append([scalar] * count if count else scalar)
    return tuple(out)


def _us(fn, number: int) -> float:
    return min(timeit.repeat(fn, number=number, repeat=5)) / number * 1e6


def bench_codec(number: int = 20000, file=sys.stdout) -> dict:
    """Prints and returns {name: (fast encode, pymavlink encode, fast decode, pymavlink decode)}
    in us."""
    enc = FastEncoder(1, 51, SIM_LINK)
    dec = FastDecoder(SIM_LINK)
    mav = mavlink.MAVLink(None, 1, 51)
    results = {}
    print(f"{'us per frame':24s} {'encode fast':>11s} {'pymavlink':>9s} {'decode fast':>11s} {'pymavlink':>9s}",
          file=file)
    for mid in SIM_LINK:
        cls = mavlink.mavlink_map[mid]
        values = sample_values(cls)
        msg = cls(*values)
        frame = enc.encode(mid, values)
        row = (_us(lambda: enc.encode(mid, values), number), _us(lambda: msg.pack(mav), number),
               _us(lambda: dec.decode(frame), number), _us(lambda: mav.parse_buffer(frame), number))
        results[cls.msgname] = row
        print(f"{cls.msgname:24s} {row[0]:11.2f} {row[1]:9.2f} {row[2]:11.2f} {row[3]:9.2f}", file=file)

    msgs = [mavlink.mavlink_map[mid](*sample_values(mavlink.mavlink_map[mid])) for mid in PLANT_STEP]
    values = [sample_values(mavlink.mavlink_map[mid]) for mid in PLANT_STEP]
    datagram = b"".join(enc.encode(mid, v) for mid, v in zip(PLANT_STEP, values))
    row = (_us(lambda: b"".join([enc.encode(mid, v) for mid, v in zip(PLANT_STEP, values)]), number // 4),
           _us(lambda: b"".join([m.pack(mav) for m in msgs]), number // 4),
           _us(lambda: dec.decode(datagram), number // 4), _us(lambda: mav.parse_buffer(datagram), number // 4))
    results["plant step datagram"] = row
    print(f"{'plant step (4 frames)':24s} {row[0]:11.2f} {row[1]:9.2f} {row[2]:11.2f} {row[3]:9.2f}", file=file)
    return results


if __name__ == "__main__":
    bench_codec()
