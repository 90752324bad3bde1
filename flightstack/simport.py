"""The flight controller's end of the sim link (docs/sim-link.md): the socket, the handshake,
busy polling at --speed max, answering a re-sent step, and the link-loss timer.

Process edge: it reads the wall clock for those timers only. What arrives is decoded by
flightstack/mavlink/simlink.py into typed values for the flight core.
"""
from __future__ import annotations

import os
import socket
import time

from flightstack.mavlink.links import parse_url
from flightstack.mavlink.simlink import SimLinkCodec

HELLO_INTERVAL_S = 1.0
FAST_GAP_S = 0.001         # sensor datagrams closer than this: the plant runs unpaced (--speed max)
SPIN_S = 0.002             # ... then poll for the next one this long before sleeping in select()


class SimPort:
    def __init__(self, url: str, period_us: int, truth: bool = False, system_id: int = 1):
        kind, host, port = parse_url(url if url.startswith("udp") else "udpout:" + url)
        self.codec = SimLinkCodec(system_id)
        self.period_us = period_us
        self.truth = truth                 # ask the plant for ground truth (the truth estimator)
        self.plant_addr = (socket.gethostbyname(host), port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1" if host in ("127.0.0.1", "localhost") else "0.0.0.0", 0))
        self.sock.setblocking(False)
        self.connected = False
        self.last_tick_wall = 0.0          # wall time of the last HIL_SENSOR
        self.last_hello = -1e9
        self.fast = False                  # the plant runs unpaced: poll rather than sleep
        self.strangers = 0                 # datagrams from anyone but the plant, dropped
        self.ignored_acks = 0              # handshake answers after the lockstep started, ignored

    @property
    def local_port(self) -> int:
        return self.sock.getsockname()[1]

    def hello_due(self, now: float) -> bool:
        return not self.connected and now - self.last_hello >= HELLO_INTERVAL_S

    def hello(self, now: float) -> None:
        self.last_hello = now
        try:
            self.sock.sendto(self.codec.hello(self.period_us, self.truth), self.plant_addr)
        except OSError:
            pass        # the plant is not up yet; try again in a second

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.plant_addr)

    def receive(self):
        """The typed values of every datagram waiting from the plant."""
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except ConnectionRefusedError:
                continue      # ICMP from a hello sent before the plant was up
            if addr != self.plant_addr:
                self.strangers += 1
                continue
            yield self.codec.decode(data)

    def tick_heard(self, now: float) -> None:
        """A HIL_SENSOR arrived at wall time `now`."""
        self.connected = True
        self.fast = now - self.last_tick_wall < FAST_GAP_S
        self.last_tick_wall = now

    def spin(self, now: float):
        """At --speed max, poll the socket (yielding the CPU between polls) instead of going to
        sleep: the plant answers within microseconds, and waking a sleeping process costs more
        than that on these machines. Returns the typed values of one datagram, or None."""
        sock = self.sock
        end = now + SPIN_S
        while True:
            try:
                data, addr = sock.recvfrom(65535)
            except BlockingIOError:
                if time.monotonic() > end:
                    self.fast = False
                    return None
                os.sched_yield()
                continue
            except ConnectionRefusedError:
                continue
            if addr != self.plant_addr:
                self.strangers += 1
                continue
            return self.codec.decode(data)

    def lost(self, now: float, timeout_s: float) -> bool:
        return self.connected and now - self.last_tick_wall > timeout_s

    def close(self) -> None:
        self.sock.close()
