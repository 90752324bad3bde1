"""Cost of the sim link's MAVLink codec: quadcommon.fastmav against pymavlink's generic path.

    python -m closedloop.bench_codec

Per message: us per encode (fast: `FastEncoder.encode`; pymavlink: `pack` of a message object
built beforehand, which leaves out the cost of building it) and per decode of one frame (fast:
`FastDecoder.decode`; pymavlink: `MAVLink.parse_buffer`). Then one lockstep step through the
two sim-link codecs, values to bytes to values: the plant's datagram (`sitl.simlink.Encoder.step`
with HIL_GPS, HIL_STATE_QUATERNION, LOCAL_POSITION_NED, HIL_SENSOR; the flight controller's
`SimLinkCodec.decode`) and the answer (`SimLinkCodec.actuators`, the plant's `Decoder.decode`),
beside pymavlink packing and parsing the same frames. Figures are printed, not asserted: they
depend on the machine and on what else runs on it (the minimum of several repeats is taken).
"""
from __future__ import annotations

import sys
import timeit

from pymavlink.dialects.v20 import common as mavlink

from flightstack.mavlink.simlink import SimLinkCodec
from quadcommon.fastmav import FastDecoder, FastEncoder
from sitl.sensors import GpsSample, InertialSample, TruthSample
from sitl.simlink import Decoder, Encoder

SIM_LINK = [mavlink.MAVLINK_MSG_ID_HIL_SENSOR, mavlink.MAVLINK_MSG_ID_HIL_GPS,
            mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
            mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS, mavlink.MAVLINK_MSG_ID_HEARTBEAT,
            mavlink.MAVLINK_MSG_ID_COMMAND_LONG, mavlink.MAVLINK_MSG_ID_COMMAND_ACK]

# A hovering vehicle near the default home, as the plant's sensor models would report it.
SENSOR = InertialSample((0.012, -0.034, -9.801), (0.0012, -0.0021, 0.0003), (0.2101, 0.0149, 0.4302),
                        955.123, 488.05, 11.83)
TRUTH = TruthSample((0.99998, 0.0021, -0.0013, 0.0054), (0.001, -0.002, 0.0003), 47.3977421, 8.5455943,
                    489.987, (0.0123, -0.0456, -1.987), (0.011, -0.013, 0.004), (0.01, -0.03, -9.81))
GPS = GpsSample(3, 47.3977423, 8.5455941, 490.01, (0.013, -0.011, 0.006), 0.5, 0.8, 10)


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


def _row(fast_encode, slow_encode, fast_decode, slow_decode, number: int, file, name: str) -> tuple:
    row = tuple(_us(fn, number) for fn in (fast_encode, slow_encode, fast_decode, slow_decode))
    print(f"{name:24s} {row[0]:11.2f} {row[1]:9.2f} {row[2]:11.2f} {row[3]:9.2f}", file=file)
    return row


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
        results[cls.msgname] = _row(lambda: enc.encode(mid, values), lambda: msg.pack(mav),
                                    lambda: dec.decode(frame), lambda: mav.parse_buffer(frame),
                                    number, file, cls.msgname)

    # The sim-link codecs' figures include turning values into MAVLink's units and back (the
    # pymavlink columns do not: they only pack and parse the same frames).
    print(file=file)
    print(f"{'us per lockstep step':24s} {'sim link':>11s} {'pymavlink':>9s} {'sim link':>11s} {'pymavlink':>9s}",
          file=file)
    plant_enc, plant_dec, fc = Encoder(), Decoder(), SimLinkCodec()
    for name, gps in (("plant datagram, GPS", GPS), ("plant datagram", None)):
        datagram = plant_enc.step(2000, SENSOR, TRUTH, gps)
        msgs = mav.parse_buffer(datagram)
        assert len(fc.decode(datagram)) == len(msgs) - 1       # truth takes two frames
        results[name] = _row(lambda: plant_enc.step(2000, SENSOR, TRUTH, gps), lambda: [m.pack(mav) for m in msgs],
                             lambda: fc.decode(datagram), lambda: mav.parse_buffer(datagram), number // 4, file, name)
    answer = fc.actuators(2000, (0.61, 0.62, 0.63, 0.64), True)
    [msg] = mav.parse_buffer(answer)
    results["actuator answer"] = _row(lambda: fc.actuators(2000, (0.61, 0.62, 0.63, 0.64), True),
                                      lambda: msg.pack(mav), lambda: plant_dec.decode(answer),
                                      lambda: mav.parse_buffer(answer), number, file, "actuator answer")
    return results


if __name__ == "__main__":
    bench_codec()
