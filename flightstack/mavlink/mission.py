"""The MAVLink mission protocol (mission_type 0): the upload and download state machines. The
mission itself is the vehicle's (flightstack/mission/store.py); this module moves items in and
out of it and turns the store's events into MISSION_CURRENT and MISSION_ITEM_REACHED.

Upload: MISSION_COUNT -> the vehicle requests every item (MISSION_REQUEST_INT, addressed to the
sender; legacy MISSION_REQUEST if the sender refuses INT) -> MISSION_ITEM_INT or MISSION_ITEM ->
MISSION_ACK. Items are checked as they arrive; the first bad one ends the upload with the
matching MISSION_ACK error and the old mission stays.

A transfer belongs to one sender (address, system and component) and one count. A request
unanswered for 250 ms is sent again (MAVLink's per-item timeout); the transfer goes on as long as
the sender keeps answering (any item from it, a duplicate too, counts), and is discarded
(MISSION_ACK OPERATION_CANCELLED) after SILENCE_TIMEOUT_S of its silence, so that a stale
transfer can never be continued by a later upload. That is PX4's protocol timeout (5 s,
mavlink_mission.h), not the spec's 1.5 s client default: at 40 % loss each way a request is
answered with probability 0.36, six unanswered requests in a row (1.5 s) happen to 7 % of the
items, and a 100-item upload almost never finished; twenty in a row (5 s) happen to 1 in 10,000.
The price: a new upload from the same sender whose MISSION_COUNT is lost within 5 s of an
abandoned one could still answer the old transfer's requests (the dialect has no opaque_id to
tell them apart). A new MISSION_COUNT from the same sender restarts; one from another sender while a
transfer is live is DENIED. Duplicates are ignored (the request for the missing item is already
out); an item that was never requested (a sequence gap) ends the upload with
MAV_MISSION_INVALID_SEQUENCE. Geofence and rally missions are refused (MAV_MISSION_UNSUPPORTED);
partial writes too. pymavlink 2.4.50's dialect has no opaque_id fields, so none are sent.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

from quadcommon import mission as mi
from flightstack import limits
from flightstack.core import FlightCore
from flightstack.events import ItemReached, MissionProgress, Severity
from flightstack.mavlink.codec import mavlink
from flightstack.mission.store import LIMIT
from flightstack.modes import Mode

M = mavlink
ITEM_TIMEOUT_S = 0.25          # MAVLink's per-item timeout: re-request after this
SILENCE_TIMEOUT_S = 5.0        # PX4's protocol timeout: a sender silent this long has gone


class Sender(Protocol):
    def reply(self, link, addr, msg) -> None: ...

    def broadcast(self, msg) -> None: ...

    def say(self, text: str, severity: Severity) -> None: ...


@dataclass
class Transfer:
    link: object
    addr: tuple
    system: int
    component: int
    count: int
    items: list = field(default_factory=list)
    use_int: bool = True
    last_request: float = 0.0      # wall time of the last request sent
    last_heard: float = 0.0        # wall time of the sender's last message in this transfer

    def owns(self, addr, src) -> bool:
        return self.addr == addr and (self.system, self.component) == src


def item_from_int(m) -> mi.MissionItem:
    glob = m.frame in mi.GLOBAL_FRAMES
    scale = 1e-7 if glob else 1e-4
    return mi.MissionItem(m.command, m.frame, m.param1, m.param2, m.param3, m.param4,
                          m.x * scale, m.y * scale, m.z, bool(m.autocontinue))


def item_from_float(m) -> mi.MissionItem:
    return mi.MissionItem(m.command, m.frame, m.param1, m.param2, m.param3, m.param4,
                          m.x, m.y, m.z, bool(m.autocontinue))


def _int(v: float, scale: float) -> int:
    return 0 if not math.isfinite(v) else int(round(v * scale))


def mission_current(core: FlightCore):
    store = core.mission
    total = store.total if store.items else 65535
    mode = 1 if core.commander.mode == Mode.MISSION else 2
    return M.MAVLink_mission_current_message(min(store.current, 65535), min(total, 65535), int(store.state), mode)


def event_message(core: FlightCore, ev):
    """The MAVLink message of a mission event, or None if `ev` is not one."""
    if type(ev) is ItemReached:
        return M.MAVLink_mission_item_reached_message(ev.seq)
    if type(ev) is MissionProgress:
        return mission_current(core)
    return None


class MissionProtocol:
    def __init__(self, core: FlightCore, out: Sender):
        self.core = core
        self.out = out
        self.transfer: Transfer | None = None
        self.done_transfer: Transfer | None = None   # to re-ACK a repeated last item
        self.cancelled = 0

    # -- sending -------------------------------------------------------------------------
    def _ack(self, link, addr, src, result: int, mission_type: int = 0) -> None:
        self.out.reply(link, addr, M.MAVLink_mission_ack_message(src[0], src[1], result, mission_type))

    def _say(self, text: str, severity=Severity.WARNING) -> None:
        self.out.say(text, severity)

    def _commit(self, items) -> None:
        self.core.mission_commit(items)

    # -- protocol --------------------------------------------------------------------------
    def handle(self, m, link, addr, now: float) -> None:
        t = m.get_type()
        src = (m.get_srcSystem(), m.get_srcComponent())
        mtype = getattr(m, "mission_type", 0)
        if t == "MISSION_COUNT":
            self._on_count(m, link, addr, src, now)
        elif t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._on_item(m, t == "MISSION_ITEM_INT", link, addr, src, now)
        elif t == "MISSION_REQUEST_LIST":
            n = self.core.mission.total if mtype == 0 else 0
            self.out.reply(link, addr, M.MAVLink_mission_count_message(src[0], src[1], n, mtype))
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._on_request(m, t == "MISSION_REQUEST_INT", link, addr, src)
        elif t == "MISSION_ACK":
            tr = self.transfer
            if tr is not None and tr.owns(addr, src) and m.type == M.MAV_MISSION_UNSUPPORTED and tr.use_int:
                tr.use_int = False          # the sender wants legacy MISSION_REQUEST (PX4 toggles too)
                tr.last_heard = now
                self._request(tr, now)
        elif t == "MISSION_CLEAR_ALL":
            if mtype in (0, M.MAV_MISSION_TYPE_ALL):
                self._commit(())
            self._ack(link, addr, src, M.MAV_MISSION_ACCEPTED, mtype)
        elif t == "MISSION_SET_CURRENT":
            r = self.core.mission_set_current(m.seq)
            if not r.ok:
                self._say(r.reason)
        elif t == "MISSION_WRITE_PARTIAL_LIST":
            self._ack(link, addr, src, M.MAV_MISSION_UNSUPPORTED, mtype)
            self._say("Partial mission updates are not supported: upload the whole mission")

    def _live(self, now: float) -> Transfer | None:
        """The transfer in progress, after discarding it if its sender went silent."""
        tr = self.transfer
        if tr is not None and now - tr.last_heard >= SILENCE_TIMEOUT_S:
            self.transfer = None
            self.cancelled += 1
            self._ack(tr.link, tr.addr, (tr.system, tr.component), M.MAV_MISSION_OPERATION_CANCELLED)
            self._say(f"Mission upload timed out waiting for item {len(tr.items)}; the previous mission is kept")
            return None
        return tr

    def _on_count(self, m, link, addr, src, now) -> None:
        mtype = m.mission_type
        if mtype != 0:
            name = {1: "Geofence", 2: "Rally point"}.get(mtype, f"Mission type {mtype}")
            self._ack(link, addr, src, M.MAV_MISSION_UNSUPPORTED, mtype)
            self._say(f"{name} missions are not supported")
            return
        tr = self._live(now)
        if tr is not None and not tr.owns(addr, src):
            self._ack(link, addr, src, M.MAV_MISSION_DENIED)
            self._say("Mission upload refused: another upload is in progress")
            return
        self.transfer = None
        if m.count > LIMIT:
            self._ack(link, addr, src, M.MAV_MISSION_NO_SPACE)
            self._say(f"Mission upload refused: {m.count} items, the limit is {LIMIT}")
            return
        if m.count == 0:
            self._commit(())
            self._ack(link, addr, src, M.MAV_MISSION_ACCEPTED)
            return
        self.transfer = Transfer(link, addr, src[0], src[1], m.count, last_heard=now)
        self.done_transfer = None
        self._request(self.transfer, now)

    def _home_up(self) -> float:
        home = self.core.commander.home
        return home[2] if home else 0.0

    def _request(self, tr: Transfer, now: float) -> None:
        seq = len(tr.items)
        msg = (M.MAVLink_mission_request_int_message if tr.use_int else M.MAVLink_mission_request_message)(
            tr.system, tr.component, seq, 0)
        self.out.reply(tr.link, tr.addr, msg)
        tr.last_request = now

    def _on_item(self, m, is_int: bool, link, addr, src, now) -> None:
        if m.mission_type != 0:
            return
        tr = self._live(now)
        if tr is None or not tr.owns(addr, src):
            done = self.done_transfer
            if done is not None and done.owns(addr, src) and m.seq == done.count - 1:
                self._ack(link, addr, src, M.MAV_MISSION_ACCEPTED)   # our ACK was lost
            return
        expected = len(tr.items)
        if m.seq < expected:
            tr.last_heard = now     # the sender is still answering (a re-sent or delayed copy):
            return                  # the next request is out already
        if m.seq > expected:
            # Never requested: a correct sender only answers requests, even over a link that
            # duplicates and reorders. The upload ends; the previous mission stays.
            self.transfer = None
            self._ack(link, addr, src, M.MAV_MISSION_INVALID_SEQUENCE)
            self._say(f"Mission upload refused: item {m.seq} arrived while item {expected} was "
                      "expected; the previous mission is kept")
            return
        item = item_from_int(m) if is_int else item_from_float(m)
        bad = mi.check_item(item) or limits.mission_item(item, self.core.geo_home, self._home_up())
        if bad is not None:
            code, why = bad
            self.transfer = None
            self._ack(link, addr, src, getattr(M, "MAV_MISSION_" + code))
            self._say(f"Mission upload refused at item {m.seq}: {why}; the previous mission is kept")
            return
        tr.items.append(item)
        tr.last_heard = now
        if len(tr.items) == tr.count:
            self.transfer = None
            self.done_transfer = tr
            self._commit(tr.items)
            self._ack(link, addr, src, M.MAV_MISSION_ACCEPTED)
        else:
            self._request(tr, now)

    def _on_request(self, m, is_int: bool, link, addr, src) -> None:
        items = self.core.mission.items
        if m.mission_type != 0 or not 0 <= m.seq < len(items):
            self._ack(link, addr, src, M.MAV_MISSION_INVALID_SEQUENCE, m.mission_type)
            return
        it = items[m.seq]
        cur = 1 if m.seq == self.core.mission.current else 0
        if is_int:
            scale = 1e7 if it.frame in mi.GLOBAL_FRAMES else 1e4
            msg = M.MAVLink_mission_item_int_message(
                src[0], src[1], m.seq, it.frame, it.command, cur, int(it.autocontinue), it.param1, it.param2,
                it.param3, it.param4, _int(it.x, scale), _int(it.y, scale), it.z, 0)
        else:
            msg = M.MAVLink_mission_item_message(
                src[0], src[1], m.seq, it.frame, it.command, cur, int(it.autocontinue), it.param1, it.param2,
                it.param3, it.param4, it.x, it.y, it.z, 0)
        self.out.reply(link, addr, msg)

    def poll(self, now: float) -> None:
        """Timeouts of an upload in progress (wall time, at the process edge)."""
        tr = self._live(now)
        if tr is not None and now - tr.last_request >= ITEM_TIMEOUT_S:
            self._request(tr, now)
