"""The ground-station side of the MAVLink mission protocol: upload, download, clear, with the
spec's timeouts and retries, over a groundstation.client.Gcs connection.

    upload(gcs, items)      -> raises MissionError with the vehicle's MISSION_ACK result if refused
    download(gcs)           -> list of MissionItem
"""
from __future__ import annotations

import math
import time

from pymavlink.dialects.v20 import common as mavlink

from quadcommon import mission as mi

M = mavlink
REQUEST_TIMEOUT_S = 1.5      # MAVLink's recommended default: COUNT, LIST, CLEAR
ITEM_TIMEOUT_S = 0.25        # ... and for a single mission item
RETRIES = 5
ITEM_RETRIES = 10            # a download asks again for one item this often: each try is cheap
                             # (250 ms), and over a lossy link five are not always enough


class MissionError(RuntimeError):
    def __init__(self, message: str, result: int | None = None):
        super().__init__(message)
        self.result = result


def result_name(code: int) -> str:
    e = M.enums["MAV_MISSION_RESULT"].get(code)
    return e.name.replace("MAV_MISSION_", "") if e else str(code)


def _item_int(seq: int, it: mi.MissionItem, current: int = 0, target: int = 1):
    scale = 1e7 if it.frame in mi.GLOBAL_FRAMES else 1e4
    x = 0 if not math.isfinite(it.x) else int(round(it.x * scale))
    y = 0 if not math.isfinite(it.y) else int(round(it.y * scale))
    return M.MAVLink_mission_item_int_message(target, 1, seq, it.frame, it.command, current, int(it.autocontinue),
                                              it.param1, it.param2, it.param3, it.param4, x, y, it.z, 0)


def _item_float(seq: int, it: mi.MissionItem, current: int = 0, target: int = 1):
    return M.MAVLink_mission_item_message(target, 1, seq, it.frame, it.command, current, int(it.autocontinue),
                                          it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, 0)


def upload(gcs, items, mission_type: int = 0, timeout_s: float = REQUEST_TIMEOUT_S, retries: int = RETRIES,
           progress=None) -> None:
    """Upload `items`; returns when the vehicle ACKs ACCEPTED. Re-sends MISSION_COUNT when the
    vehicle's first request does not come, answers every request it makes (in any order,
    repeated or not) with the item it asks for, as the spec's upload sequence has it, and
    re-sends the last item while the final MISSION_ACK does not come."""
    items = list(items)
    with gcs.lock:
        n = gcs.count
    gcs.mav.mission_count_send(gcs.target, 1, len(items), mission_type)
    last_activity = time.monotonic()
    attempts = 0
    sent = set()
    builder = _item_int
    last_resend = 0.0
    while True:
        try:
            m = _next(gcs, n, ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), 0.1)
        except TimeoutError:
            m = None
        if m is None:
            now = time.monotonic()
            if items and len(sent) == len(items) and now - max(last_activity, last_resend) > ITEM_TIMEOUT_S:
                # Every item is out but the ACK is not here (lost, like any message): send the
                # last item again; the vehicle answers a repeated last item with its ACK.
                gcs.mav.send(builder(len(items) - 1, items[-1], 1 if len(items) == 1 else 0))
                last_resend = now
            if time.monotonic() - last_activity > timeout_s:
                attempts += 1
                if attempts > retries:
                    raise MissionError(f"mission upload timed out after {retries} retries "
                                       f"({len(sent)} of {len(items)} items requested)")
                if not sent:
                    gcs.mav.mission_count_send(gcs.target, 1, len(items), mission_type)
                last_activity = time.monotonic()
            continue
        n = m._index + 1
        if getattr(m, "mission_type", 0) != mission_type:
            continue
        last_activity = time.monotonic()
        attempts = 0
        t = m.get_type()
        if t == "MISSION_ACK":
            if m.type == M.MAV_MISSION_ACCEPTED:
                if len(items) == 0 or len(sent) == len(items):
                    return
                continue      # a stale ACK from an earlier transfer
            raise MissionError(f"vehicle refused the mission: {result_name(m.type)}", m.type)
        seq = m.seq
        if not 0 <= seq < len(items):
            continue
        builder = _item_int if t == "MISSION_REQUEST_INT" else _item_float
        gcs.mav.send(builder(seq, items[seq], 1 if seq == 0 else 0, gcs.target))
        sent.add(seq)
        if progress is not None:
            progress(len(sent), len(items))


def _next(gcs, n: int, types, timeout: float):
    """The first message of `types` among those received after the first n (tags it with its
    position as m._index)."""
    deadline = time.monotonic() + timeout
    with gcs.lock:
        while True:
            first = gcs.count - len(gcs.messages)
            for i, m in enumerate(list(gcs.messages)[max(n - first, 0):]):
                if m.get_type() in types:
                    m._index = max(n, first) + i
                    return m
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError
            gcs.lock.wait(min(left, 0.05))


def download(gcs, mission_type: int = 0, timeout_s: float = REQUEST_TIMEOUT_S, retries: int = RETRIES,
             item_timeout_s: float = ITEM_TIMEOUT_S, item_retries: int = ITEM_RETRIES):
    """The vehicle's mission, item by item with MISSION_REQUEST_INT, then our MISSION_ACK."""
    with gcs.lock:
        n = gcs.count
    count = None
    for _ in range(retries + 1):
        gcs.mav.mission_request_list_send(gcs.target, 1, mission_type)
        try:
            m = _next(gcs, n, ("MISSION_COUNT",), timeout_s)
            count = m.count
            n = m._index + 1
            break
        except TimeoutError:
            continue
    if count is None:
        raise MissionError("no MISSION_COUNT from the vehicle")
    items = []
    for seq in range(count):
        for attempt in range(item_retries + 1):
            gcs.mav.mission_request_int_send(gcs.target, 1, seq, mission_type)
            try:
                deadline = time.monotonic() + item_timeout_s
                while True:
                    m = _next(gcs, n, ("MISSION_ITEM_INT",), max(deadline - time.monotonic(), 0.001))
                    n = m._index + 1
                    if m.seq == seq:
                        break
                scale = 1e-7 if m.frame in mi.GLOBAL_FRAMES else 1e-4
                items.append(mi.MissionItem(m.command, m.frame, m.param1, m.param2, m.param3, m.param4,
                                            m.x * scale, m.y * scale, m.z, bool(m.autocontinue)))
                break
            except TimeoutError:
                if attempt == item_retries:
                    raise MissionError(f"no item {seq} from the vehicle after {item_retries} retries") from None
    gcs.mav.mission_ack_send(gcs.target, 1, M.MAV_MISSION_ACCEPTED, mission_type)
    return items


def clear(gcs, mission_type: int = 0, timeout_s: float = REQUEST_TIMEOUT_S) -> int:
    with gcs.lock:
        n = gcs.count
    for _ in range(RETRIES + 1):
        gcs.mav.mission_clear_all_send(gcs.target, 1, mission_type)
        try:
            return _next(gcs, n, ("MISSION_ACK",), timeout_s).type
        except TimeoutError:
            continue
    raise MissionError("no MISSION_ACK for MISSION_CLEAR_ALL")
