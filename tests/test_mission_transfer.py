"""The mission upload state machine (flightstack/mavlink/mission.py) on a virtual clock: the
per-item timeout and its retries, patience while the sender keeps answering, the silence
timeout that discards a stale transfer (so it can never be continued by a later upload), one
sender per transfer, and uploads over a simulated lossy link. The SITL tests (test_mission_protocol.py) fly the same over real UDP."""
import math

import pytest

from flightstack.control.gains import load_preset
from flightstack.core import FlightCore
from flightstack.mavlink.codec import mavlink as M
from flightstack.mavlink.mission import ITEM_TIMEOUT_S, SILENCE_TIMEOUT_S, MissionProtocol
from flightstack.params import build_registry
from quadcommon.airframe import load_airframe
from quadcommon.geodesy import DEFAULT_HOME, Home


class Out:
    """What the protocol sends, by kind."""

    def __init__(self):
        self.sent = []
        self.texts = []

    def reply(self, link, addr, msg):
        self.sent.append((addr, msg))

    def broadcast(self, msg):
        self.sent.append((None, msg))

    def say(self, text, severity):
        self.texts.append(text)

    def of(self, kind):
        return [m for _, m in self.sent if m.get_type() == kind]


def core():
    af = load_airframe("iris")
    g = load_preset("iris")
    return FlightCore(af, g, build_registry(g, "smc-aladrc"), 500.0, Home(*DEFAULT_HOME))


def frame(msg, system=255, component=190):
    """A message as the vehicle receives it (with its sender's header)."""
    mav = M.MAVLink(None, srcSystem=system, srcComponent=component)
    return mav.decode(bytearray(msg.pack(mav)))


def item(seq, x=1.0):
    return frame(M.MAVLink_mission_item_int_message(1, 1, seq, M.MAV_FRAME_LOCAL_NED, M.MAV_CMD_NAV_WAYPOINT,
                                                    0, 1, 0, 0, 0, math.nan, int(x * 1e4), 0, -2.0, 0))


A = ("127.0.0.1", 5000)
B = ("127.0.0.1", 6000)


@pytest.fixture
def proto():
    c = core()
    out = Out()
    return MissionProtocol(c, out), out, c


def upload_all(p, addr, n, now=0.0, x=1.0):
    p.handle(frame(M.MAVLink_mission_count_message(1, 1, n, 0)), None, addr, now)
    for k in range(n):
        p.handle(item(k, x), None, addr, now)


def test_an_unanswered_request_is_re_sent_every_250_ms_until_the_silence_timeout(proto):
    p, out, c = proto
    p.handle(frame(M.MAVLink_mission_count_message(1, 1, 3, 0)), None, A, 0.0)
    t = 0.0
    while t < SILENCE_TIMEOUT_S + 1.0:
        t += 0.01
        p.poll(t)
    requests = out.of("MISSION_REQUEST_INT")
    assert [r.seq for r in requests] == [0] * round(SILENCE_TIMEOUT_S / ITEM_TIMEOUT_S)   # 5 s: 20
    acks = out.of("MISSION_ACK")
    assert [a.type for a in acks] == [M.MAV_MISSION_OPERATION_CANCELLED]
    assert c.mission.items == ()


def test_a_slow_but_answering_sender_keeps_its_transfer(proto):
    """At 40 % loss most items need retries; the transfer goes on while the sender answers
    within the silence timeout, however many retries that takes."""
    p, out, c = proto
    n = 4
    now = 0.0
    p.handle(frame(M.MAVLink_mission_count_message(1, 1, n, 0)), None, A, now)
    for k in range(n):
        answer_at = now + SILENCE_TIMEOUT_S - 0.05               # just before the silence limit
        while now < answer_at:
            now += 0.01
            p.poll(now)
        p.handle(item(k), None, A, now)
    assert len(out.of("MISSION_REQUEST_INT")) > 5 * n            # many retries in all
    assert [a.type for a in out.of("MISSION_ACK")] == [M.MAV_MISSION_ACCEPTED]
    assert len(c.mission.items) == n


def test_a_stale_transfer_is_never_continued_by_a_later_upload(proto):
    """The red-team splice: an upload abandoned at item 1, then a new upload whose MISSION_COUNT
    is lost, whose sender answers the old request for item 1. Once the old transfer has been
    silent for the timeout it is discarded, so the new items go nowhere and the old mission stays."""
    p, out, c = proto
    upload_all(p, A, 2, x=7.0)                                   # the mission in force
    assert [it.x for it in c.mission.items] == [7.0, 7.0]
    p.handle(frame(M.MAVLink_mission_count_message(1, 1, 3, 0)), None, A, 10.0)
    p.handle(item(0, x=1.0), None, A, 10.0)                     # ... then abandoned
    now = 10.0
    while now < 10.0 + SILENCE_TIMEOUT_S + 0.1:
        now += 0.01
        p.poll(now)
    assert out.of("MISSION_ACK")[-1].type == M.MAV_MISSION_OPERATION_CANCELLED
    p.handle(item(1, x=2.0), None, A, now)                      # the new upload's item 1
    p.handle(item(2, x=2.0), None, A, now)
    assert [it.x for it in c.mission.items] == [7.0, 7.0]
    assert out.of("MISSION_ACK")[-1].type == M.MAV_MISSION_OPERATION_CANCELLED


def test_one_sender_per_transfer(proto):
    p, out, c = proto
    p.handle(frame(M.MAVLink_mission_count_message(1, 1, 2, 0)), None, A, 0.0)
    p.handle(frame(M.MAVLink_mission_count_message(1, 1, 2, 0), system=254), None, B, 0.1)
    assert out.of("MISSION_ACK")[-1].type == M.MAV_MISSION_DENIED
    p.handle(item(0), None, B, 0.1)                              # B's items do not count
    p.handle(item(0), None, A, 0.2)
    p.handle(item(1), None, A, 0.2)
    assert out.of("MISSION_ACK")[-1].type == M.MAV_MISSION_ACCEPTED and len(c.mission.items) == 2
    # the same sender restarting is fine: a new count replaces its own transfer
    p.handle(frame(M.MAVLink_mission_count_message(1, 1, 3, 0)), None, A, 1.0)
    p.handle(frame(M.MAVLink_mission_count_message(1, 1, 1, 0)), None, A, 1.1)
    p.handle(item(0, x=3.0), None, A, 1.1)
    assert [it.x for it in c.mission.items] == [3.0]



def lossy_upload(p, out, n, loss, seed, limit_s=900.0):
    """Upload n items to `p` over a simulated link that loses each message with probability
    `loss`, both ways (the client answers every request that reaches it, and re-sends its
    MISSION_COUNT after 1.5 s without a request, as groundstation.missionclient does). Returns
    (the type of the vehicle's MISSION_ACK, virtual seconds taken)."""
    import random
    rng = random.Random(seed)
    now, seen, last_count, requested = 0.0, 0, 0.0, False
    p.handle(frame(M.MAVLink_mission_count_message(1, 1, n, 0)), None, A, now)
    while now < limit_s:
        new, seen = out.sent[seen:], len(out.sent)
        for _, m in new:
            if m.get_type() == "MISSION_ACK":
                return m.type, now                                # the vehicle's verdict
            if rng.random() < loss:
                continue                                          # lost on the way to the client
            if m.get_type() == "MISSION_REQUEST_INT":
                requested = True
                if rng.random() >= loss:                          # the answer gets through
                    p.handle(item(m.seq), None, A, now)
        if not requested and now - last_count >= 1.5:
            last_count = now
            if rng.random() >= loss:
                p.handle(frame(M.MAVLink_mission_count_message(1, 1, n, 0)), None, A, now)
        now += 0.01
        p.poll(now)
    return None, now


def test_100_items_upload_over_40_percent_loss_each_way(proto):
    """The red team's case: at 40 % loss a request is answered with probability 0.36, so runs of
    six unanswered requests (1.5 s, the old limit) end 7 % of the items; the transfer must live
    while the sender answers at all (SILENCE_TIMEOUT_S of silence)."""
    p, out, c = proto
    result, took = lossy_upload(p, out, 100, 0.4, seed=11)
    assert result == M.MAV_MISSION_ACCEPTED, (result, took)
    assert len(c.mission.items) == 100
    assert took < 100 * 0.25 * 4                        # about 0.44 s an item on average
