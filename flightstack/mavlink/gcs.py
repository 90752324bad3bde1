"""The GCS side of the flight controller: links, message dispatch, streams, and the answers
ground stations expect (handshake, commands, parameters, missions, FTP refusal, ping)."""
from __future__ import annotations

import math
import struct
from typing import Protocol

from quadcommon.frames import ned_to_enu
from flightstack import limits
from flightstack.core import FlightCore
from flightstack.events import ACCEPTED, Event, Reply, Result, Severity
from flightstack.mavlink import commands as cmds
from flightstack.mavlink.codec import AUTOPILOT_COMPONENT, SYSTEM_ID, Codec, mavlink
from flightstack.mavlink.framing import Signer
from flightstack.mavlink.links import Link
from flightstack.mavlink.logproto import LogProtocol, LogRecorder
from flightstack.mavlink.mission import MissionProtocol, event_message
from flightstack.mavlink.offboard_msgs import attitude_setpoint_from_message, setpoint_from_message
from flightstack.mavlink.paramproto import ParamProtocol
from flightstack.mavlink.telemetry import (DEFAULT_RATES, ID_TO_STREAM, Telemetry, command_ack,
                                            statustext)

M = mavlink
HEARTBEAT_FLOOR_S = 1.0          # wall-clock floor: a heartbeat at least this often on every link
GCS_TYPES = {M.MAV_TYPE_GCS}
FTP_NAK = 129
FTP_ERR_FILE_NOT_FOUND = 10
ENCODE_LOG_INTERVAL_S = 5.0      # wall time between log lines about one message that cannot be encoded


class ParamStorage(Protocol):
    """The parameter file (the process edge does its I/O)."""

    def save(self) -> str | None:
        """Write the values in force; returns why it failed, or None."""

    def command(self, op: int) -> Reply:
        """MAV_CMD_PREFLIGHT_STORAGE param1: 0 read from file, 1 write to file, 2 defaults."""


class NoStorage:
    def save(self) -> str | None:
        return None

    def command(self, op: int) -> Reply:
        return Reply(Result.FAILED, "No parameter file: start the flight controller with --params FILE")


class GcsServer:
    def __init__(self, core: FlightCore, urls: list[str], signing_key: bytes | None = None,
                 storage: "ParamStorage | None" = None, log=None, flight_logs=None, log_epoch_us: int = 0,
                 system_id: int = SYSTEM_ID):
        """`storage` does the parameter file's I/O (the process edge's); `log(text)` takes one
        line for the operator's console; `flight_logs` (flightstack.flightlog.FlightLogs) keeps
        a log of each armed flight, stamped log_epoch_us + simulated time; `system_id` is the
        vehicle's (instance i of a swarm is i + 1)."""
        self.core = core
        self.system_id = system_id
        self.codec = Codec(system_id)
        # Frames are encoded once, unsigned and with seq 0; each link stamps (and signs) them
        # per destination (framing.py).
        self._encoder = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=AUTOPILOT_COMPONENT)
        signer = None
        if signing_key is not None:
            self.codec.set_signing(signing_key)
            signer = Signer(signing_key, self.codec.mav.signing.timestamp)
        self.telemetry = Telemetry(core, system_id)
        self.links = [Link.open(u, DEFAULT_RATES, signer) for u in urls]
        self.params = ParamProtocol(core.params)
        self.commands = cmds.CommandHandler(self)
        self.mission = MissionProtocol(core, self)
        self.logproto = LogProtocol(flight_logs)
        self.recorder = None if flight_logs is None else \
            LogRecorder(flight_logs, lambda: log_epoch_us + core.time_us)
        self.sinks = self.links + ([self.recorder] if self.recorder else [])   # what streams go to
        self.storage = storage or NoStorage()
        self.log = log
        self._home_sent_version = -1
        self.rejected = 0
        self._after_ack: list = []          # encoded messages a command asked for, sent after its ACK
        self._last_sp_warning = -1e9
        self.last_gcs_heartbeat = None      # wall time of the newest GCS heartbeat on any link
        self.now = 0.0
        self.encode_errors = 0              # messages dropped because a value did not fit
        self._encode_logged: dict[str, float] = {}

    # -- sending -------------------------------------------------------------------------
    def encode(self, msg) -> bytes:
        """The message's bytes, or b"" (nothing is sent) if a value does not fit its field: an
        encoding error must never stop the vehicle. Values are bounded where they enter
        (flightstack.limits); this is the last line, and it says so in the log."""
        try:
            return msg.pack(self._encoder)
        except (struct.error, OverflowError, ValueError, TypeError) as exc:
            self._encode_failed(msg.get_type(), exc)
            return b""

    def build(self, name: str) -> list:
        """The messages of stream `name` now; [] if building them failed (as `encode`)."""
        try:
            return self.telemetry.build(name)
        except (OverflowError, ValueError, TypeError, ZeroDivisionError) as exc:
            self._encode_failed(name, exc)
            return []

    def _encode_failed(self, name: str, exc: Exception) -> None:
        self.encode_errors += 1
        last = self._encode_logged.get(name)
        if last is not None and self.now - last < ENCODE_LOG_INTERVAL_S:
            return
        self._encode_logged[name] = self.now
        if self.log is not None:
            self.log(f"dropped {name}: a value does not fit its MAVLink field "
                     f"({type(exc).__name__}: {exc}); {self.encode_errors} dropped so far")

    def broadcast(self, msg) -> None:
        data = self.encode(msg)
        for link in self.sinks:
            link.send(data, self.now)

    def reply(self, link: Link, addr, msg) -> None:
        link.send_to(addr, self.encode(msg))

    def say(self, text: str, severity: Severity = Severity.INFO) -> None:
        for m in statustext(int(severity), text):
            self.broadcast(m)

    # -- geometry helpers ----------------------------------------------------------------
    def home_amsl(self) -> float:
        home = self.core.commander.home
        return self.core.geo_home.alt_m + (home[2] if home else 0.0)

    def local_enu(self, lat: float, lon: float, alt_amsl: float):
        return ned_to_enu(self.core.geo_home.to_local(lat, lon, alt_amsl))

    # -- receiving -----------------------------------------------------------------------
    def sockets(self):
        return [link.sock for link in self.links]

    def poll(self, link: Link, now: float) -> None:
        self.now = now
        for data, addr in link.receive(now):
            msgs = self.codec.decode(data)
            if msgs:
                link.heard(addr, now)           # a valid (signed, with signing on) frame: a peer
            for m in msgs:
                try:
                    self.dispatch(m, link, addr, now)
                except (ValueError, OverflowError) as exc:
                    # A value pymavlink decoded but we cannot use (NaN or inf where a whole number
                    # belongs, ...); anything else is a bug and is not hidden here.
                    self.rejected += 1
                    self.reply(link, addr, statustext(int(Severity.WARNING),
                                                      f"Rejected {m.get_type()}: {exc}")[0])
                    if self.log is not None and self.rejected <= 20:
                        self.log(f"rejected {m.get_type()}: {type(exc).__name__}: {exc}")

    def _for_us(self, m) -> bool:
        ts = getattr(m, "target_system", 0)
        tc = getattr(m, "target_component", 0)
        return ts in (0, self.system_id) and tc in (0, AUTOPILOT_COMPONENT)

    def dispatch(self, m, link: Link, addr, now: float) -> None:
        t = m.get_type()
        peer = link.peers.get(addr)
        if peer is not None:
            peer.system, peer.component = m.get_srcSystem(), m.get_srcComponent()
        if t == "HEARTBEAT":
            if peer is not None:
                peer.mav_type = m.type
                peer.last_heartbeat = now
            if m.type in GCS_TYPES:
                self.last_gcs_heartbeat = now
            return
        if not self._for_us(m):
            return
        if t.startswith("MISSION_"):
            self.mission.handle(m, link, addr, now)
            return
        handler = getattr(self, "on_" + t.lower(), None)
        if handler is not None:
            handler(m, link, addr, now)

    def on_command_long(self, m, link, addr, now):
        self._command(cmds.from_long(m), link, addr)

    def on_command_int(self, m, link, addr, now):
        self._command(cmds.from_int(m), link, addr)

    def _command(self, c: cmds.Command, link, addr) -> None:
        reply = self.commands.handle(c, link, addr)
        # the ACK goes first: a requested message follows it (MAVSDK waits for the ACK)
        self.reply(link, addr, command_ack(c.command, reply.result, c.source[0], c.source[1]))
        for data in self._after_ack:
            link.send_to(addr, data)
        self._after_ack = []
        if reply.reason:
            sev = Severity.CRITICAL if reply.result in (Result.DENIED, Result.TEMPORARILY_REJECTED) \
                else Severity.WARNING
            self.say(reply.reason, sev)

    def on_set_mode(self, m, link, addr, now):
        # QGC changes PX4 modes with this message; it has no ACK (the heartbeat confirms).
        if not m.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.say("SET_MODE ignored: only custom (PX4) modes are supported", Severity.WARNING)
            return
        main, sub = (m.custom_mode >> 16) & 0xFF, (m.custom_mode >> 24) & 0xFF
        reply = self.commands.set_mode(main, sub)
        if reply.reason:
            self.say(reply.reason, Severity.CRITICAL)

    # -- parameters ----------------------------------------------------------------------
    def on_param_request_list(self, m, link, addr, now):
        self.params.request_list(link)

    def on_param_request_read(self, m, link, addr, now):
        msg, err = self.params.read(m.param_id, m.param_index)
        if msg is not None:
            self.reply(link, addr, msg)
        else:
            self.reply(link, addr, statustext(int(Severity.WARNING), err)[0])

    def on_param_set(self, m, link, addr, now):
        msg, err = self.params.set(m.param_id, m.param_value, m.param_type)
        if not err:
            why = self.storage.save()              # saved before it is acknowledged
            if why:
                self.say(why, Severity.WARNING)
        if msg is not None:
            link.send(self.encode(msg), now)       # broadcast on the link, as the spec asks
        if err:
            self.say(err, Severity.WARNING)

    def param_storage(self, op: int) -> Reply:
        return self.storage.command(op)

    # -- requested messages and intervals -----------------------------------------------
    def request_message(self, msg_id: int, link, addr) -> Reply:
        tel = self.telemetry
        if msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            msgs = [tel.autopilot_version()]
        elif msg_id == M.MAVLINK_MSG_ID_HOME_POSITION:
            msgs = self.build("HOME_POSITION")
            if not msgs:
                return Reply(Result.TEMPORARILY_REJECTED, "")
        elif msg_id in ID_TO_STREAM:
            msgs = self.build(ID_TO_STREAM[msg_id])
            if not msgs:
                return Reply(Result.TEMPORARILY_REJECTED, "")
        else:
            return Reply(Result.UNSUPPORTED, "")
        data = [self.encode(m) for m in msgs]
        if not all(data):
            return Reply(Result.FAILED, "")         # a value does not fit (encode logged it)
        self._after_ack = data
        return ACCEPTED

    def set_interval(self, link: Link, msg_id: int, interval_us: float) -> Reply:
        name = ID_TO_STREAM.get(msg_id)
        if name is None:
            return Reply(Result.UNSUPPORTED, "")
        if interval_us == 0:
            link.rates[name] = DEFAULT_RATES[name]
        elif interval_us < 0:
            link.rates[name] = 0.0
        else:
            link.rates[name] = min(1e6 / interval_us, self.core.rate_hz)
        link.next_due.pop(name, None)
        link.next_any = 0.0
        return ACCEPTED

    def on_request_data_stream(self, m, link, addr, now):
        # Legacy; tolerated: a start request at a rate speeds up the everyday streams to it.
        if m.start_stop and m.req_message_rate > 0:
            for name in ("ATTITUDE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "VFR_HUD"):
                link.rates[name] = max(link.rates.get(name, 0.0), float(min(m.req_message_rate, 50)))
            link.next_any = 0.0

    # -- offboard --------------------------------------------------------------------------
    def on_set_position_target_local_ned(self, m, link, addr, now):
        sp, why = setpoint_from_message(m, self.core.state)
        if why:
            self._refuse_setpoint(f"SET_POSITION_TARGET_LOCAL_NED: {why}", now)
            return
        self.core.offboard.accept(sp, now, self.core.t)

    def on_set_attitude_target(self, m, link, addr, now):
        sp, why = attitude_setpoint_from_message(m, self.core.state)
        if why:
            self._refuse_setpoint(f"SET_ATTITUDE_TARGET: {why}", now)
            return
        self.core.offboard.accept(sp, now, self.core.t)

    def _refuse_setpoint(self, why: str, now: float) -> None:
        self.rejected += 1
        self.core.offboard.refuse(why)
        if self._last_sp_warning < now - 5.0:
            self._last_sp_warning = now
            self.say(f"Offboard setpoint rejected: {why}", Severity.WARNING)

    # -- onboard logs (logproto.py) --------------------------------------------------------
    def on_log_request_list(self, m, link, addr, now):
        self.logproto.request_list(link, addr, m.start, m.end)

    def on_log_request_data(self, m, link, addr, now):
        self.logproto.request_data(link, addr, m.id, m.ofs, m.count)

    def on_log_request_end(self, m, link, addr, now):
        self.logproto.request_end(link)

    def on_log_erase(self, m, link, addr, now):
        self.logproto.erase()

    def flush_logs(self, now: float) -> None:
        for link, addr, msgs in self.logproto.pending(now):
            for x in msgs:
                link.send_to(addr, self.encode(x))

    def _record(self, armed: bool) -> None:
        """The onboard log runs from arming to disarming."""
        rec = self.recorder
        if rec is None or armed == rec.recording:
            return
        if armed:
            rec.start()
            if self.log is not None:
                self.log(f"logging the flight to {rec.logs.entries()[-1].path}")
        else:
            rec.stop()

    # -- small services ------------------------------------------------------------------
    def on_ping(self, m, link, addr, now):
        if m.target_system == 0:
            self.reply(link, addr, M.MAVLink_ping_message(m.time_usec, m.seq, m.get_srcSystem(),
                                                          m.get_srcComponent()))

    def on_timesync(self, m, link, addr, now):
        if m.tc1 == 0:
            self.reply(link, addr, M.MAVLink_timesync_message(self.core.time_us * 1000, m.ts1))

    def on_file_transfer_protocol(self, m, link, addr, now):
        # No MAVLink FTP here: refuse at once, so MAVProxy falls back to the parameter protocol
        # after about a second instead of eleven.
        p = bytes(m.payload)
        seq = p[0] | (p[1] << 8)
        session, opcode = p[2], p[3]
        nak = bytearray(251)
        nak[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
        nak[2], nak[3], nak[4], nak[5] = session, FTP_NAK, 1, opcode
        nak[12] = FTP_ERR_FILE_NOT_FOUND
        self.reply(link, addr, M.MAVLink_file_transfer_protocol_message(
            0, m.get_srcSystem(), m.get_srcComponent(), list(nak)))

    # -- periodic work -------------------------------------------------------------------
    def on_tick(self, now: float, events=()) -> None:
        """Streams due at this simulated time, the core's events for the GCS (operator messages,
        mission progress), parameter lists."""
        self.now = now
        t = self.core.time_us * 1e-6
        armed = self.core.commander.armed
        if armed:
            self._record(True)
        encoded: dict[str, bytes] = {}      # each stream encoded once per tick, for all links
        for link in self.sinks:
            if t < link.next_any:
                continue
            rates, due = link.rates, link.next_due
            soonest = float("inf")
            for name, hz in rates.items():
                if hz <= 0.0:
                    continue
                nd = due.get(name)
                if nd is None or t >= nd - 1e-9:
                    # the next slot on a grid common to all streams and links (multiples of the
                    # period in simulated time), so equal-rate streams carry equal timestamps
                    nd = (math.floor(t * hz + 1e-6) + 1.0) / hz
                    due[name] = nd
                    data = encoded.get(name)
                    if data is None:
                        msgs = self.build(name)
                        data = encoded[name] = b"".join(self.encode(x) for x in msgs) if msgs else b""
                    if data:
                        link.send(data, now)
                        if name == "HEARTBEAT":
                            link.last_heartbeat_sent = now
                if nd < soonest:
                    soonest = nd
            link.next_any = soonest - 1e-9
        if self.core.commander.home_version != self._home_sent_version:
            self._home_sent_version = self.core.commander.home_version
            for hp in self.build("HOME_POSITION"):
                self.broadcast(hp)
        for ev in events:
            if type(ev) is Event:
                self.say(ev.text, ev.severity)
            else:
                msg = event_message(self.core, ev)     # None: not the GCS's (a PlantRequest; app.py forwards it)
                if msg is not None:
                    self.broadcast(msg)
        if not armed:
            self._record(False)             # after the tick's events: "Disarmed" is in the log
        if self.params.streams:             # (as the loop checks: nearly every tick has none)
            self.flush_params(now)
        if self.logproto.busy:
            self.flush_logs(now)

    def flush_params(self, now: float) -> None:
        for link, msgs in self.params.pending():
            for x in msgs:
                link.send(self.encode(x), now)

    def heartbeat_floor(self, now: float) -> None:
        """Keep every link's heartbeat at >= 1 Hz of wall time, even while simulated time
        stands still (before the plant connects) or runs slower than real time."""
        data = None
        for link in self.links:
            if now - link.last_heartbeat_sent >= HEARTBEAT_FLOOR_S:
                data = data or self.encode(self.telemetry.heartbeat_msg())
                link.send(data, now)
                link.last_heartbeat_sent = now

    def gcs_lost(self, now: float) -> bool:
        if self.last_gcs_heartbeat is None:
            return False
        return now - self.last_gcs_heartbeat > self.core.params.get("COM_DL_LOSS_T")

    def close(self) -> None:
        if self.recorder is not None:
            self.recorder.stop()
        for link in self.links:
            link.close()
