"""The mission protocol against the real flight controller over UDP: round trips, a lossy
link, broken and invalid uploads, clears, refusals, set-current, legacy messages."""
import math
import time

import pytest

from groundstation.client import Gcs
from groundstation.missionclient import MissionError, clear, download, upload
from pymavlink.dialects.v20 import common as mavlink
from quadcommon import mission as mi
from quadcommon.missionfile import load_mission
from tests.sitl_harness import LossyProxy

pytestmark = pytest.mark.slow
M = mavlink
LAT, LON = 47.397742, 8.545594


def local_items(n=6):
    items = [mi.MissionItem(mi.NAV_TAKEOFF, mi.FRAME_LOCAL_NED, z=-3.0)]
    for k in range(n):
        items.append(mi.MissionItem(mi.NAV_WAYPOINT, mi.FRAME_LOCAL_NED, 0.5, 0.5, 0.0, math.nan,
                                    float(k), float(-k), -3.0 - 0.25 * k))
    items.append(mi.MissionItem(mi.DO_CHANGE_SPEED, mi.FRAME_MISSION, 1.0, 2.0, -1.0, 0.0))
    items.append(mi.MissionItem(mi.NAV_LAND, mi.FRAME_LOCAL_NED, x=float(n - 1), y=float(1 - n), z=0.0))
    return items


def global_items():
    return [mi.MissionItem(mi.NAV_TAKEOFF, mi.FRAME_GLOBAL_RELATIVE_ALT_INT, 0, 0, 0, math.nan, LAT, LON, 5.0),
            mi.MissionItem(mi.NAV_WAYPOINT, mi.FRAME_GLOBAL_RELATIVE_ALT_INT, 2.0, 1.0, 0, 90.0,
                           LAT + 1e-4, LON + 1e-4, 6.0),
            mi.MissionItem(mi.NAV_LOITER_TIME, mi.FRAME_GLOBAL_RELATIVE_ALT, 3.0, 0, 0, math.nan,
                           LAT + 2e-4, LON, 7.0),
            mi.MissionItem(mi.NAV_RETURN_TO_LAUNCH, mi.FRAME_MISSION)]


def same(a, b):
    """Equal as the wire carries them: float32 params, 1e-7 deg or 1e-4 m positions."""
    if len(a) != len(b):
        return False
    for x, y in zip(a, b):
        if (x.command, x.frame, x.autocontinue) != (y.command, y.frame, y.autocontinue):
            return False
        for f in ("param1", "param2", "param3", "param4", "x", "y", "z"):
            u, v = getattr(x, f), getattr(y, f)
            if math.isnan(u) and math.isnan(v):
                continue
            if not math.isclose(u, v, rel_tol=1e-6, abs_tol=2e-4):
                return False
    return True


def test_upload_then_download_gives_identical_items(pair):
    g = pair.gcs
    for items in (local_items(), global_items(), list(load_mission("missions/spiral.yaml").items)):
        upload(g, items)
        assert same(download(g), items)
    cur = g.wait_for(lambda m: True, "MISSION_CURRENT", timeout=5)
    assert cur.total == len(items) and cur.mission_state == 2        # NOT_STARTED


def test_upload_through_a_lossy_link(pair_factory):
    gcs = Gcs("udpin:127.0.0.1:0")
    proxy = LossyProxy(None, drop=0.2, dup=0.05, reorder=0.05, seed=3)
    proxy.client_addr = ("127.0.0.1", gcs.conn.port.getsockname()[1])
    try:
        p = pair_factory(gcs=gcs, gcs_port=proxy.vehicle_port)
        for items in (list(load_mission("missions/spiral.yaml").items), global_items()):
            for attempt in range(3):        # a real GCS retries a failed upload, as scripts/fly does
                try:
                    upload(p.gcs, items)
                    break
                except MissionError as exc:
                    assert exc.result is None, exc          # timeouts only, never a refusal
            else:
                pytest.fail("upload failed three times over the lossy link")
            assert same(download(p.gcs), items)
        c = proxy.counts
        assert c["dropped"] > 20 and c["duplicated"] > 2 and c["reordered"] > 2, c
    finally:
        proxy.close()


def test_a_broken_upload_keeps_the_old_mission(pair):
    g = pair.gcs
    old = local_items(3)
    upload(g, old)
    # 1. the sender goes silent half way: the vehicle times out and cancels
    n = g.count
    g.mav.mission_count_send(1, 1, 5, 0)
    g._wait_after(n, lambda m: m.seq == 0, "MISSION_REQUEST_INT", 5)
    it = old[0]
    g.mav.mission_item_int_send(1, 1, 0, it.frame, it.command, 1, 1, 0, 0, 0, math.nan, 0, 0, it.z, 0)
    ack = g._wait_after(n, lambda m: True, "MISSION_ACK", 10)   # after SILENCE_TIMEOUT_S (5 s) of silence
    assert ack.type == M.MAV_MISSION_OPERATION_CANCELLED
    assert same(download(g), old)
    # 2. an invalid item half way
    bad = list(global_items())
    bad[2] = mi.MissionItem(mi.NAV_WAYPOINT, mi.FRAME_GLOBAL_RELATIVE_ALT, 0, 0, 0, math.nan, 95.0, LON, 5.0)
    with pytest.raises(MissionError) as exc:
        upload(g, bad)
    assert exc.value.result == M.MAV_MISSION_INVALID_PARAM5_X
    assert same(download(g), old)


def test_nan_coordinates_are_refused(pair):
    # MISSION_ITEM_INT's x and y are integers: NaN coordinates travel in legacy MISSION_ITEM
    g = pair.gcs
    old = local_items(2)
    upload(g, old)
    n = g.count
    g.mav.mission_count_send(1, 1, 2, 0)
    g._wait_after(n, lambda m: m.seq == 0, "MISSION_REQUEST_INT", 5)
    g.mav.mission_item_send(1, 1, 0, mi.FRAME_GLOBAL_RELATIVE_ALT, mi.NAV_WAYPOINT, 0, 1, 0, 0, 0, math.nan,
                            math.nan, LON, 5.0, 0)
    assert g._wait_after(n, lambda m: True, "MISSION_ACK", 5).type == M.MAV_MISSION_INVALID_PARAM5_X
    assert same(download(g), old)


@pytest.mark.parametrize("item,code", [
    (mi.MissionItem(mi.NAV_WAYPOINT, mi.FRAME_GLOBAL_RELATIVE_ALT, 0, 0, 0, math.nan, 95.0, LON, 5.0),
     M.MAV_MISSION_INVALID_PARAM5_X),
    (mi.MissionItem(mi.NAV_WAYPOINT, mi.FRAME_GLOBAL_RELATIVE_ALT, 0, 0, 0, math.nan, LAT, 200.0, 5.0),
     M.MAV_MISSION_INVALID_PARAM6_Y),
    (mi.MissionItem(mi.NAV_WAYPOINT, mi.FRAME_GLOBAL_RELATIVE_ALT, 0, 0, 0, math.nan, LAT, LON, math.nan),
     M.MAV_MISSION_INVALID_PARAM7),
    (mi.MissionItem(mi.NAV_WAYPOINT, 99, 0, 0, 0, math.nan, 1.0, 1.0, -2.0), M.MAV_MISSION_UNSUPPORTED_FRAME),
    (mi.MissionItem(mi.NAV_WAYPOINT, mi.FRAME_MISSION, 0, 0, 0, math.nan, 1.0, 1.0, -2.0),
     M.MAV_MISSION_UNSUPPORTED_FRAME),
    (mi.MissionItem(183, mi.FRAME_MISSION), M.MAV_MISSION_UNSUPPORTED),          # DO_SET_SERVO
    (mi.MissionItem(mi.NAV_WAYPOINT, mi.FRAME_LOCAL_NED, -1.0, 0, 0, math.nan, 1, 1, -2), M.MAV_MISSION_INVALID_PARAM1),
])
def test_invalid_items_get_the_right_ack(pair, item, code):
    g = pair.gcs
    items = local_items(2)
    items.insert(2, item)
    with pytest.raises(MissionError) as exc:
        upload(g, items)
    assert exc.value.result == code, exc.value


def test_a_sequence_gap_is_refused(pair):
    g = pair.gcs
    items = local_items(2)
    n = g.count
    g.mav.mission_count_send(1, 1, len(items), 0)
    g._wait_after(n, lambda m: m.seq == 0, "MISSION_REQUEST_INT", 5)
    it = items[2]
    g.mav.mission_item_int_send(1, 1, 2, it.frame, it.command, 0, 1, it.param1, it.param2, it.param3,
                                it.param4, int(it.x * 1e4), int(it.y * 1e4), it.z, 0)
    ack = g._wait_after(n, lambda m: True, "MISSION_ACK", 5)
    assert ack.type == M.MAV_MISSION_INVALID_SEQUENCE
    assert download(g) == []


def test_empty_mission_clear_and_refusals(pair):
    g = pair.gcs
    upload(g, local_items(2))
    upload(g, [])                                          # count 0 clears
    assert download(g) == []
    upload(g, local_items(2))
    assert clear(g) == M.MAV_MISSION_ACCEPTED
    assert download(g) == []
    cur = g.wait_for(lambda m: True, "MISSION_CURRENT", timeout=5)
    assert cur.total == 65535 and cur.mission_state == 1  # NO_MISSION
    # geofence and rally: refused cleanly; their downloads are empty
    for mtype in (1, 2):
        n = g.count
        g.mav.mission_count_send(1, 1, 3, mtype)
        ack = g._wait_after(n, lambda m: True, "MISSION_ACK", 5)
        assert ack.type == M.MAV_MISSION_UNSUPPORTED and ack.mission_type == mtype
        assert download(g, mission_type=mtype) == []
    # too many items
    n = g.count
    g.mav.mission_count_send(1, 1, 5000, 0)
    assert g._wait_after(n, lambda m: True, "MISSION_ACK", 5).type == M.MAV_MISSION_NO_SPACE
    # partial updates
    n = g.count
    g.mav.mission_write_partial_list_send(1, 1, 0, 1, 0)
    assert g._wait_after(n, lambda m: True, "MISSION_ACK", 5).type == M.MAV_MISSION_UNSUPPORTED
    g.wait_text("Partial mission updates are not supported")


def test_set_current_and_mission_current(pair):
    g = pair.gcs
    upload(g, local_items(4))
    assert g.command(224, 3) == M.MAV_RESULT_ACCEPTED
    g.wait_for(lambda m: m.seq == 3, "MISSION_CURRENT", timeout=5)
    n = g.count
    g.mav.mission_set_current_send(1, 1, 2)
    g._wait_after(n, lambda m: m.seq == 2, "MISSION_CURRENT", 5)
    assert g.command(224, 99) == M.MAV_RESULT_DENIED
    # each wait looks at everything since the start command, so that none misses its message
    # while this thread wakes from the one before (the flight goes on meanwhile)
    n = g.count
    assert g.command(300, 0, 0) == M.MAV_RESULT_ACCEPTED     # MISSION_START also arms
    g._wait_after(n, lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, "HEARTBEAT", 5)
    g._wait_after(n, lambda m: m.mission_state == 3 and m.mission_mode == 1, "MISSION_CURRENT", 10)
    g._wait_after(n, lambda m: m.seq == 1, "MISSION_ITEM_REACHED", 30)


def test_legacy_mission_messages(pair):
    g = pair.gcs
    items = local_items(2)
    n = g.count
    g.mav.mission_count_send(1, 1, len(items), 0)
    g._wait_after(n, lambda m: m.seq == 0, "MISSION_REQUEST_INT", 5)
    g.mav.mission_ack_send(1, 1, M.MAV_MISSION_UNSUPPORTED, 0)   # "no INT here": the vehicle falls back
    for seq, it in enumerate(items):
        g._wait_after(n, lambda m, s=seq: m.seq == s, "MISSION_REQUEST", 5)
        g.mav.mission_item_send(1, 1, seq, it.frame, it.command, 0, 1, it.param1, it.param2, it.param3,
                                it.param4, it.x, it.y, it.z, 0)
    assert g._wait_after(n, lambda m: True, "MISSION_ACK", 5).type == M.MAV_MISSION_ACCEPTED
    n = g.count
    g.mav.mission_request_send(1, 1, 1, 0)                      # legacy download: MISSION_ITEM back
    m = g._wait_after(n, lambda m: m.seq == 1, "MISSION_ITEM", 5)
    assert m.command == items[1].command and math.isclose(m.z, items[1].z, abs_tol=1e-6)


def test_upload_of_500_items_completes(pair):
    g = pair.gcs
    items = [mi.MissionItem(mi.NAV_WAYPOINT, mi.FRAME_LOCAL_NED, 0.1, 0.5, 0.0, math.nan, float(k % 20),
                            float(k // 20), -5.0) for k in range(500)]
    t0 = time.monotonic()
    upload(g, items)
    assert time.monotonic() - t0 < 20.0
    assert same(download(g), items)
