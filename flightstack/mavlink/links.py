"""GCS links: UDP sockets to ground stations, and the peers heard on them.

`udpout:HOST:PORT` sends to HOST:PORT from an ephemeral port (like PX4 SITL's links to 14550
and 14540); `udpin:HOST:PORT` binds HOST:PORT and waits to be talked to. Either way the link
also answers whoever talks to it: every peer heard in the last PEER_TIMEOUT_S wall seconds gets
the link's streams. Wall time is read here, at the process edge, never by the flight core.

A sender becomes a peer only once it has sent a valid MAVLink frame (a correctly signed one when
signing is on): the GCS server says so with `Link.heard` after decoding. Any datagram used to
buy 10 s of telemetry, which made the vehicle a reflector (1 byte bought 399 kB) and let
thousands of senders slow the simulation down. The table holds at most MAX_PEERS; when it is
full the peer idle longest makes room. A link's configured destination (`udpout`) is not a
peer: it always gets the streams.
"""
from __future__ import annotations

import errno
import socket
from dataclasses import dataclass, field

from flightstack.mavlink.framing import Signer, restamp

PEER_TIMEOUT_S = 10.0
MAX_PEERS = 16                 # per link; the oldest idle peer is evicted to make room
MAX_DATAGRAMS_PER_POLL = 256


class LinkError(ValueError):
    pass


def parse_url(url: str) -> tuple[str, str, int]:
    """'udpout:127.0.0.1:14550' -> ('udpout', '127.0.0.1', 14550)."""
    parts = url.split(":")
    if len(parts) != 3 or parts[0] not in ("udpout", "udpin", "udp"):
        raise LinkError(f"link must be udpout:HOST:PORT or udpin:HOST:PORT, got {url!r}")
    kind, host, port_s = parts
    try:
        port = int(port_s)
    except ValueError:
        raise LinkError(f"bad port in {url!r}") from None
    if not 0 < port < 65536:
        raise LinkError(f"port out of range in {url!r}")
    if kind == "udp":
        kind = "udpout"
    return kind, host or "127.0.0.1", port


@dataclass
class Peer:
    addr: tuple[str, int]
    last_seen: float
    system: int = 0
    component: int = 0
    mav_type: int = -1           # from its HEARTBEAT, -1 if none yet
    last_heartbeat: float = 0.0


class PeerTable:
    """The peers of one link, by address: at most `limit`, each forgotten PEER_TIMEOUT_S after
    it was last heard."""

    def __init__(self, limit: int = MAX_PEERS):
        self.limit = limit
        self._peers: dict[tuple[str, int], Peer] = {}
        self.evicted = 0

    def __len__(self) -> int:
        return len(self._peers)

    def __contains__(self, addr) -> bool:
        return addr in self._peers

    def get(self, addr) -> Peer | None:
        return self._peers.get(addr)

    def heard(self, addr, now: float) -> Peer:
        """`addr` sent a valid frame at wall time `now`: it is (still) a peer."""
        p = self._peers.get(addr)
        if p is None:
            self.expire(now)
            if len(self._peers) >= self.limit:
                idle = min(self._peers.values(), key=lambda q: q.last_seen)
                del self._peers[idle.addr]
                self.evicted += 1
            p = self._peers[addr] = Peer(addr, now)
        p.last_seen = now
        return p

    def expire(self, now: float) -> None:
        for addr in [a for a, p in self._peers.items() if now - p.last_seen > PEER_TIMEOUT_S]:
            del self._peers[addr]

    def addresses(self, now: float) -> list[tuple[str, int]]:
        self.expire(now)
        return list(self._peers)


@dataclass
class Link:
    url: str
    sock: socket.socket
    dest: tuple[str, int] | None
    peers: PeerTable = field(default_factory=PeerTable)
    rates: dict = field(default_factory=dict)        # stream name -> Hz
    next_due: dict = field(default_factory=dict)     # stream name -> simulated time (s)
    next_any: float = 0.0                            # earliest of next_due (s)
    sent: int = 0
    received: int = 0
    last_heartbeat_sent: float = 0.0
    signer: Signer | None = None                     # signs what it sends, when signing is on
    tx_seq: dict = field(default_factory=dict)       # destination -> its next sequence number

    @classmethod
    def open(cls, url: str, default_rates: dict, signer: Signer | None = None) -> "Link":
        kind, host, port = parse_url(url)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
        try:
            if kind == "udpin":
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                sock.bind((host, port))
                dest = None
            else:
                sock.bind(("0.0.0.0" if host not in ("127.0.0.1", "localhost") else "127.0.0.1", 0))
                dest = (socket.gethostbyname(host), port)
        except OSError as exc:
            sock.close()
            raise LinkError(f"cannot open {url}: {exc.strerror}") from None
        sock.setblocking(False)
        return cls(url, sock, dest, rates=dict(default_rates), signer=signer)

    def targets(self, now: float) -> list[tuple[str, int]]:
        out = [] if self.dest is None else [self.dest]
        addrs = self.peers.addresses(now)
        if len(self.tx_seq) > len(addrs) + 1:          # forget the sequences of gone peers
            keep = set(addrs) | {self.dest}
            self.tx_seq = {a: n for a, n in self.tx_seq.items() if a in keep}
        for addr in addrs:
            if addr != self.dest:
                out.append(addr)
        return out

    def heard(self, addr, now: float) -> Peer:
        """`addr` sent this link a valid MAVLink frame: it gets the link's streams."""
        return self.peers.heard(addr, now)

    def send(self, data: bytes, now: float) -> None:
        if not data:
            return            # a message that could not be encoded (GcsServer.encode logged it)
        for addr in self.targets(now):
            self.send_to(addr, data)

    def send_to(self, addr, data: bytes) -> None:
        """Send frames encoded with any sequence number: each destination gets its own
        consecutive ones (framing.py)."""
        if not data:
            return
        data, self.tx_seq[addr] = restamp(data, self.tx_seq.get(addr, 0), self.signer)
        try:
            self.sock.sendto(data, addr)
            self.sent += 1
        except OSError as exc:
            # Nobody listening yet (ICMP port unreachable) or a full buffer: a GCS link is best
            # effort; the next message will try again.
            if exc.errno not in (errno.ECONNREFUSED, errno.EAGAIN, errno.ENOBUFS, errno.EHOSTUNREACH,
                                 errno.ENETUNREACH, errno.EPERM):
                raise

    def receive(self, now: float) -> list[tuple[bytes, tuple[str, int]]]:
        out = []
        for _ in range(MAX_DATAGRAMS_PER_POLL):
            try:
                data, addr = self.sock.recvfrom(4096)
            except BlockingIOError:
                break
            except ConnectionRefusedError:
                continue          # an ICMP error from an earlier send, not data
            except OSError:
                break
            self.received += 1
            out.append((data, addr))
        return out

    def close(self) -> None:
        self.sock.close()

