"""Onboard flight logs (flightstack/flightlog.py) and the MAVLink log protocol that serves them
(flightstack/mavlink/logproto.py): empty before the first flight, one complete log per armed
flight, downloaded byte for byte and read by pymavlink."""
import math
import time

import pytest

from flightstack.flightlog import FlightLogs
from flightstack.mavlink.logproto import LogProtocol
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M
from tests.test_sitl import takeoff_and_wait


def _drain(proto):
    out = []
    while proto.busy:
        for _, _, msgs in proto.pending():
            out += msgs
    return out


def test_log_protocol_lists_reads_and_erases(tmp_path):
    logs = FlightLogs(tmp_path, max_logs=3)
    proto = LogProtocol(logs)
    proto.request_list("link", None, 0, 0xFFFF)
    [e] = _drain(proto)
    assert (e.id, e.num_logs, e.last_log_num, e.size) == (0, 0, 0, 0)      # the spec's "no logs"
    for k in range(5):                                                   # bounded: 3 kept
        logs.start(1_700_000_000 + k)
        logs.write(1_700_000_000_000_000 + k, [bytes([k]) * (100 + k)])
        logs.stop()
    proto.request_list("link", None, 0, 0xFFFF)
    entries = _drain(proto)
    assert [(e.id, e.num_logs, e.last_log_num, e.size, e.time_utc) for e in entries] == \
        [(i, 3, 2, 108 + k, 1_700_000_000 + k) for i, k in enumerate(range(2, 5))]
    proto.request_data("link", None, 1, 0, 0xFFFFFFFF)
    data = _drain(proto)
    assert [d.ofs for d in data] == [0, 90]
    got = b"".join(bytes(d.data[:d.count]) for d in data)
    assert got == (tmp_path / "flight-0004.tlog").read_bytes() and data[-1].count < 90
    proto.request_data("link", None, 1, 90, 5)
    [d] = _drain(proto)
    assert (d.ofs, d.count) == (90, 5)
    proto.request_data("link", None, 1, 10_000, 90)                     # past the end: count 0
    [d] = _drain(proto)
    assert d.count == 0
    proto.erase()
    assert logs.entries() == []


def _list(g):
    n = g.count
    g.mav.log_request_list_send(1, 1, 0, 0xFFFF)
    first = g._wait_after(n, lambda m: True, "LOG_ENTRY", 5)
    want = max(first.num_logs, 1)
    deadline = time.monotonic() + 5
    while True:
        with g.lock:
            got = [m for m in g._since(n) if m.get_type() == "LOG_ENTRY"]
        if len({m.id for m in got}) >= want or time.monotonic() > deadline:
            return got
        time.sleep(0.05)


def _download(g, entry, timeout=30.0):
    """All of a log, as QGC fetches it: the whole log, then any chunk that went missing."""
    n = g.count
    g.mav.log_request_data_send(1, 1, entry.id, 0, 0xFFFFFFFF)
    chunks = {}
    deadline = time.monotonic() + timeout
    quiet = time.monotonic()
    asks = 0
    while sum(len(c) for c in chunks.values()) < entry.size:
        assert time.monotonic() < deadline, f"{len(chunks)} chunks of {math.ceil(entry.size / 90)}"
        with g.lock:
            new = g._since(n)
            n = g.count
            if not new:
                g.lock.wait(0.05)
        for m in new:
            if m.get_type() == "LOG_DATA" and m.id == entry.id and m.count:
                chunks[m.ofs] = bytes(m.data[:m.count])
                quiet = time.monotonic()
        if time.monotonic() - quiet > 0.3:
            missing = next(o for o in range(0, entry.size, 90) if o not in chunks)
            g.mav.log_request_data_send(1, 1, entry.id, missing, 90 * 32)
            asks += 1
            quiet = time.monotonic()
    g.mav.log_request_end_send(1, 1)
    return b"".join(chunks[k] for k in sorted(chunks)), asks


@pytest.mark.slow
def test_a_flight_is_logged_and_downloads_completely(pair_factory, tmp_path):
    folder = tmp_path / "logs"
    p = pair_factory(fc_args=["--log-dir", str(folder)])
    g = p.gcs
    [e] = _list(g)
    assert e.num_logs == 0                                   # nothing before the first flight
    takeoff_and_wait(g, 2.0)
    assert g.land() == M.MAV_RESULT_ACCEPTED
    g.wait_for(lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, "HEARTBEAT", timeout=60)
    g.wait_sim(1.0)
    [e] = _list(g)
    assert (e.id, e.num_logs, e.last_log_num) == (0, 1, 0) and e.size > 50_000
    assert abs(e.time_utc - time.time()) < 600
    data, asks = _download(g, e)
    assert asks <= 3, f"{asks} re-requests: the vehicle sends faster than a client reads (measured: 0)"
    [path] = folder.glob("*.tlog")
    assert data == path.read_bytes() and len(data) == e.size
    out = tmp_path / "down.tlog"
    out.write_bytes(data)
    log = mavutil.mavlink_connection(str(out))
    seen, texts, stamps, last_seq, breaks = {}, [], [], None, 0
    while True:
        m = log.recv_match()
        if m is None:
            break
        t = m.get_type()
        seen[t] = seen.get(t, 0) + 1
        stamps.append(m._timestamp)
        if last_seq is not None and (m.get_seq() - last_seq) % 256 != 1:
            breaks += 1
        last_seq = m.get_seq()
        if t == "STATUSTEXT":
            texts.append(m.text)
    assert breaks == 0 and seen.get("BAD_DATA", 0) == 0
    assert {"HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED", "POSITION_TARGET_LOCAL_NED", "EXTENDED_SYS_STATE"} <= set(seen)
    assert "Armed" in texts[0] and any("Disarmed" in t for t in texts[-2:]), texts
    # simulated time: 50 Hz attitude over the flight's span of simulated seconds
    span = stamps[-1] - stamps[0]
    assert 5.0 < span < 60.0 and seen["ATTITUDE"] == pytest.approx(50 * span, rel=0.05)
