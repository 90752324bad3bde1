"""The MAVLink mission protocol (mission_type 0) and the mission the vehicle holds.

Upload: MISSION_COUNT -> the vehicle requests every item (MISSION_REQUEST_INT, addressed to the
sender; legacy MISSION_REQUEST if the sender refuses INT) -> MISSION_ITEM_INT or MISSION_ITEM ->
MISSION_ACK. Items are checked as they arrive; the first bad one ends the upload with the
matching MISSION_ACK error and the old mission stays. A request unanswered for 250 ms is sent
again, up to 5 times (MAVLink's recommended timeouts); after that the upload is cancelled.
Duplicates are ignored (the request for the missing item is already out, and is repeated on
timeout); an item that was never requested (a sequence gap) ends the upload with
MAV_MISSION_INVALID_SEQUENCE.
Geofence and rally missions are refused (MAV_MISSION_UNSUPPORTED); partial writes too.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from quadcommon import mission as mi
from flightstack.events import ACCEPTED, Event, Reply, Result, Severity
from flightstack.mavlink.codec import mavlink
from flightstack.mission.executor import MissionBehaviour, to_targets
from flightstack.modes import Mode

M = mavlink
LIMIT = 2000
ITEM_TIMEOUT_S = 0.25
RETRIES = 5
STATE_NO_MISSION, STATE_NOT_STARTED, STATE_ACTIVE, STATE_PAUSED, STATE_COMPLETE = 1, 2, 3, 4, 5


@dataclass
class Transfer:
    link: object
    addr: tuple
    system: int
    component: int
    count: int
    items: list
    use_int: bool = True
    last_request: float = 0.0
    retries: int = 0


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


class MissionManager:
    """Owns the vehicle's mission; plugs into the commander as the MISSION mode provider."""

    def __init__(self, gcs):
        self.gcs = gcs
        self.items: tuple = ()
        self.current = 0
        self.state = STATE_NO_MISSION
        self.transfer: Transfer | None = None
        self.done_transfer: Transfer | None = None   # to re-ACK a repeated last item
        self.running: MissionBehaviour | None = None     # the executor flying it, if any
        self.version = 0
        gcs.core.commander.providers[Mode.MISSION] = self
        gcs.mission = self
        gcs.telemetry.mission = self

    @property
    def core(self):
        return self.gcs.core

    # -- the ModeProvider interface --------------------------------------------------------
    def available(self) -> str | None:
        return None if self.items else "no mission"

    def behaviour(self, t: float, state) -> MissionBehaviour:
        core = self.core
        home = core.commander.home or state.pos_enu_m
        targets = to_targets(self.items, core.geo_home, home)
        if self.current >= len(self.items):
            self.current = 0
        b = MissionBehaviour(t, state, core.params, targets, self.current,
                             int(core.params.get("MIS_TRAJ")), core.commander.ground_z, home)
        self.running = b
        self.state = STATE_ACTIVE
        self._send_current()
        return b

    # -- sending -------------------------------------------------------------------------
    def _to(self, link, addr, msg) -> None:
        self.gcs.reply(link, addr, msg)

    def _ack(self, link, addr, system, component, result: int, mission_type: int = 0) -> None:
        self._to(link, addr, M.MAVLink_mission_ack_message(system, component, result, mission_type))

    def current_message(self):
        total = len(self.items) if self.items else 65535
        mode = 1 if self.core.commander.mode == Mode.MISSION else 2
        return M.MAVLink_mission_current_message(self.current, total, self.state, mode)

    def _send_current(self) -> None:
        self.gcs.broadcast(self.current_message(), self.gcs.now)

    def _say(self, text: str, severity=Severity.WARNING) -> None:
        self.gcs.say(Event(severity, text), self.gcs.now)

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
            n = len(self.items) if mtype == 0 else 0
            self._to(link, addr, M.MAVLink_mission_count_message(src[0], src[1], n, mtype))
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._on_request(m, t == "MISSION_REQUEST_INT", link, addr, src)
        elif t == "MISSION_ACK":
            tr = self.transfer
            if tr is not None and tr.addr == addr and m.type == M.MAV_MISSION_UNSUPPORTED and tr.use_int:
                tr.use_int = False          # the sender wants legacy MISSION_REQUEST (PX4 toggles too)
                self._request(tr, now)
        elif t == "MISSION_CLEAR_ALL":
            if mtype in (0, M.MAV_MISSION_TYPE_ALL):
                self._commit(())
            self._ack(link, addr, src[0], src[1], M.MAV_MISSION_ACCEPTED, mtype)
        elif t == "MISSION_SET_CURRENT":
            r = self.set_current(m.seq)
            if not r.ok:
                self._say(r.reason)
        elif t == "MISSION_WRITE_PARTIAL_LIST":
            self._ack(link, addr, src[0], src[1], M.MAV_MISSION_UNSUPPORTED, mtype)
            self._say("Partial mission updates are not supported: upload the whole mission")

    def _on_count(self, m, link, addr, src, now) -> None:
        mtype = m.mission_type
        if mtype != 0:
            name = {1: "Geofence", 2: "Rally point"}.get(mtype, f"Mission type {mtype}")
            self._ack(link, addr, src[0], src[1], M.MAV_MISSION_UNSUPPORTED, mtype)
            self._say(f"{name} missions are not supported")
            return
        tr = self.transfer
        if tr is not None and tr.addr != addr and now - tr.last_request < ITEM_TIMEOUT_S * (RETRIES + 1):
            self._ack(link, addr, src[0], src[1], M.MAV_MISSION_DENIED)
            self._say("Mission upload refused: another upload is in progress")
            return
        if m.count > LIMIT:
            self.transfer = None
            self._ack(link, addr, src[0], src[1], M.MAV_MISSION_NO_SPACE)
            self._say(f"Mission upload refused: {m.count} items, the limit is {LIMIT}")
            return
        if m.count == 0:
            self.transfer = None
            self._commit(())
            self._ack(link, addr, src[0], src[1], M.MAV_MISSION_ACCEPTED)
            return
        self.transfer = Transfer(link, addr, src[0], src[1], m.count, [])
        self.done_transfer = None
        self._request(self.transfer, now)

    def _request(self, tr: Transfer, now: float) -> None:
        seq = len(tr.items)
        msg = (M.MAVLink_mission_request_int_message if tr.use_int else M.MAVLink_mission_request_message)(
            tr.system, tr.component, seq, 0)
        self._to(tr.link, tr.addr, msg)
        tr.last_request = now

    def _on_item(self, m, is_int: bool, link, addr, src, now) -> None:
        if m.mission_type != 0:
            return
        tr = self.transfer
        if tr is None or tr.addr != addr:
            done = self.done_transfer
            if done is not None and done.addr == addr and m.seq == done.count - 1:
                self._ack(link, addr, src[0], src[1], M.MAV_MISSION_ACCEPTED)   # our ACK was lost
            return
        expected = len(tr.items)
        if m.seq < expected:
            return       # a duplicate (a re-sent or delayed copy): the next request is out already
        if m.seq > expected:
            # Never requested: a correct sender only answers requests, even over a link that
            # duplicates and reorders. The upload ends; the previous mission stays.
            self.transfer = None
            self._ack(link, addr, src[0], src[1], M.MAV_MISSION_INVALID_SEQUENCE)
            self._say(f"Mission upload refused: item {m.seq} arrived while item {expected} was "
                      "expected; the previous mission is kept")
            return
        item = item_from_int(m) if is_int else item_from_float(m)
        bad = mi.check_item(item)
        if bad is not None:
            code, why = bad
            self.transfer = None
            self._ack(link, addr, src[0], src[1], getattr(M, "MAV_MISSION_" + code))
            self._say(f"Mission upload refused at item {m.seq}: {why}; the previous mission is kept")
            return
        tr.items.append(item)
        tr.retries = 0
        if len(tr.items) == tr.count:
            self.transfer = None
            self.done_transfer = tr
            self._commit(tuple(tr.items))
            self._ack(link, addr, src[0], src[1], M.MAV_MISSION_ACCEPTED)
        else:
            self._request(tr, now)

    def _on_request(self, m, is_int: bool, link, addr, src) -> None:
        if m.mission_type != 0 or not 0 <= m.seq < len(self.items):
            self._ack(link, addr, src[0], src[1], M.MAV_MISSION_INVALID_SEQUENCE, m.mission_type)
            return
        it = self.items[m.seq]
        cur = 1 if m.seq == self.current else 0
        if is_int:
            scale = 1e7 if it.frame in mi.GLOBAL_FRAMES else 1e4
            msg = M.MAVLink_mission_item_int_message(
                src[0], src[1], m.seq, it.frame, it.command, cur, int(it.autocontinue), it.param1, it.param2,
                it.param3, it.param4, _int(it.x, scale), _int(it.y, scale), it.z, 0)
        else:
            msg = M.MAVLink_mission_item_message(
                src[0], src[1], m.seq, it.frame, it.command, cur, int(it.autocontinue), it.param1, it.param2,
                it.param3, it.param4, it.x, it.y, it.z, 0)
        self._to(link, addr, msg)

    def poll(self, now: float) -> None:
        """Timeouts of an upload in progress (wall time, at the process edge)."""
        tr = self.transfer
        if tr is None or now - tr.last_request < ITEM_TIMEOUT_S:
            return
        if tr.retries >= RETRIES:
            self.transfer = None
            self._ack(tr.link, tr.addr, tr.system, tr.component, M.MAV_MISSION_OPERATION_CANCELLED)
            self._say(f"Mission upload timed out waiting for item {len(tr.items)}; the previous mission is kept")
            return
        tr.retries += 1
        self._request(tr, now)

    def _commit(self, items: tuple) -> None:
        cmd = self.core.commander
        self.items = items
        self.current = 0
        self.version += 1
        self.running = None
        self.state = STATE_NOT_STARTED if items else STATE_NO_MISSION
        if cmd.mode == Mode.MISSION and cmd.armed:
            self._say("Mission changed in flight: holding", Severity.WARNING)
            cmd.set_mode(self.core.time_us * 1e-6, self.core.state, Mode.HOLD)
        self._send_current()

    # -- commands ------------------------------------------------------------------------
    def start(self, first) -> Reply:
        if not self.items:
            return Reply(Result.DENIED, "Mission start denied! No valid mission")
        if first is not None and math.isfinite(first) and first >= 0:
            if int(first) >= len(self.items):
                return Reply(Result.DENIED, f"Mission start denied: no item {int(first)}")
            self.current = int(first)
        cmd = self.core.commander
        t = self.core.time_us * 1e-6
        if self.state == STATE_COMPLETE:
            self.current = 0 if first is None or not math.isfinite(first) or first < 0 else self.current
        r = cmd.set_mode(t, self.core.state, Mode.MISSION)
        if not r.ok:
            return r
        return cmd.arm(t, self.core.state, self.core.readiness())

    def set_current(self, seq) -> Reply:
        if seq is None or not math.isfinite(seq) or not 0 <= int(seq) < len(self.items):
            return Reply(Result.DENIED, f"Set current mission item denied: no item {seq}")
        self.current = int(seq)
        cmd = self.core.commander
        if self.state == STATE_COMPLETE:
            self.state = STATE_NOT_STARTED
        if cmd.mode == Mode.MISSION and cmd.armed and self.core.state is not None:
            cmd.set_mode(self.core.time_us * 1e-6, self.core.state, Mode.MISSION)
        self._send_current()
        return ACCEPTED

    # -- progress ------------------------------------------------------------------------
    def after_tick(self) -> None:
        """Report what the executor did this tick: reached items, the current item, the end."""
        b = self.running
        if b is None:
            return
        changed = False
        while b.reached:
            seq = b.reached.pop(0)
            self.gcs.broadcast(M.MAVLink_mission_item_reached_message(seq), self.gcs.now)
        if b.current != self.current and b.current < len(self.items):
            self.current = b.current
            changed = True
        if b.complete and self.state != STATE_COMPLETE:
            self.state = STATE_COMPLETE
            changed = True
        elif not b.complete:
            state = STATE_ACTIVE if self.core.commander.mode == Mode.MISSION else STATE_PAUSED
            if state != self.state:
                self.state = state
                changed = True
        if changed:
            self._send_current()
