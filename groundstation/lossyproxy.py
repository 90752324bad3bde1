"""A UDP proxy that loses, duplicates and reorders datagrams, for tests and benchmarks of
MAVLink over bad links (tests/test_mission_protocol.py, groundstation/bench_lossy.py)."""
from __future__ import annotations

import socket


class LossyProxy:
    """A UDP proxy between a client and the vehicle that drops, duplicates and reorders
    datagrams in both directions (seeded, so a failing run can be replayed).

    The vehicle sends to `vehicle_port` (use it as the pair's GCS port); the proxy forwards to
    the client at `client_addr`; what the client sends to the proxy goes to the vehicle."""

    def __init__(self, client_addr, drop=0.2, dup=0.05, reorder=0.05, seed=1):
        import random
        import threading
        self.client_addr = client_addr
        self.drop, self.dup, self.reorder = drop, dup, reorder
        self.rng = random.Random(seed)
        self.v = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.v.bind(("127.0.0.1", 0))
        self.c = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.c.bind(("127.0.0.1", 0))
        self.vehicle_port = self.v.getsockname()[1]
        self.vehicle_addr = None
        self.held = {"up": None, "down": None}
        self.counts = {"passed": 0, "dropped": 0, "duplicated": 0, "reordered": 0}
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _forward(self, sock, data, addr, way):
        r = self.rng.random()
        if r < self.drop:
            self.counts["dropped"] += 1
            return
        if r < self.drop + self.reorder and self.held[way] is None:
            self.held[way] = (data, addr)          # sent after the next one
            self.counts["reordered"] += 1
            return
        sock.sendto(data, addr)
        self.counts["passed"] += 1
        if self.rng.random() < self.dup:
            sock.sendto(data, addr)
            self.counts["duplicated"] += 1
        if self.held[way] is not None:
            d, a = self.held[way]
            self.held[way] = None
            sock.sendto(d, a)

    def _run(self):
        import select
        while not self._stop.is_set():
            r, _, _ = select.select([self.v, self.c], [], [], 0.05)
            for s in r:
                try:
                    data, addr = s.recvfrom(65535)
                except OSError:
                    continue
                if s is self.v:
                    self.vehicle_addr = addr
                    self._forward(self.c, data, self.client_addr, "down")
                elif self.vehicle_addr is not None:
                    self._forward(self.v, data, self.vehicle_addr, "up")

    def close(self):
        self._stop.set()
        self._t.join(2)
        self.v.close()
        self.c.close()
