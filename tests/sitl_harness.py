"""Starting the real SITL pair for tests: free ports, the real processes over real UDP on
loopback, and nothing left behind (the processes die with their launcher, and every fixture
stops them even when a test fails)."""
from __future__ import annotations

import re
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

from groundstation.client import Gcs
from groundstation.truth import TruthListener
from groundstation.launcher import Sitl, SitlConfig, free_udp_port
from groundstation.lossyproxy import LossyProxy  # noqa: F401  (tests import it from here)

ROOT = Path(__file__).resolve().parents[1]
PREARM = 0x10000000             # MAV_SYS_STATUS_PREARM_CHECK


class Pair:
    """A running pair plus a GCS client listening on its GCS port."""

    def __init__(self, speed="max", plant_args=(), fc_args=(), gcs_port=None, gcs=None, ready=True, **cfg):
        """`ready`: wait until the vehicle reports ready to arm (SYS_STATUS PREARM_CHECK healthy:
        the EKF aligned and using GPS, about 11 s of simulated time), as a ground station does."""
        self.gcs = gcs or Gcs("udpin:127.0.0.1:0")
        self.truth = TruthListener()           # the plant's ground truth, to measure against
        if gcs_port is None:
            gcs_port = self.gcs.conn.port.getsockname()[1]
        self.log_path = Path(tempfile.mkstemp(prefix="sitl-", suffix=".log")[1])
        self.cfg = SitlConfig(speed=speed, gcs_port=gcs_port, api_port=free_udp_port(),
                              sim_port=free_udp_port(), plant_args=list(plant_args),
                              truth_port=cfg.pop("truth_port", None) or self.truth.port,
                              fc_args=list(fc_args), **cfg)
        self._log = open(self.log_path, "w")
        self.sitl = Sitl(self.cfg, log=self._log)
        self.sitl.start()
        why = self.sitl.wait_ready(30.0)
        if why:
            self.close()
            raise RuntimeError(f"SITL did not start: {why}\n{self.log()}")
        self.gcs.wait_heartbeat(10.0)
        if ready:
            try:
                self.gcs.wait_for(lambda m: m.onboard_control_sensors_health & PREARM, "SYS_STATUS", timeout=30.0)
            except TimeoutError:
                self.close()
                raise RuntimeError(f"the vehicle did not report ready to arm\n{self.log()}") from None

    @property
    def client_addr(self):
        return ("127.0.0.1", self.gcs.conn.port.getsockname()[1])

    def log(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text()

    def ports(self) -> dict:
        """Every UDP port the pair listens on or sends from (from their start-up lines)."""
        text = self.log()
        out = {"sim": self.cfg.sim_port}
        m = re.search(r"sim link from port (\d+)", text)
        if m:
            out["fc_sim"] = int(m.group(1))
        for i, p in enumerate(re.findall(r"\(from port (\d+)\)", text)):
            out[f"fc_gcs{i}"] = int(p)
        return out

    def close(self):
        try:
            self.sitl.stop()
        finally:
            self.gcs.close()
            self.truth.close()
            self._log.close()

    def true_ned(self):
        """The plant's true position (NED m from home) now."""
        s = self.truth.latest
        return None if s is None else s.pos_ned_m


def run_cli(*args, timeout=60):
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout)


class Fleet:
    """A running world of n vehicles (one plant, n flight controllers with their instance
    numbers, as `scripts/sitl-up --vehicles n` starts them), on free ports: a GCS client per
    vehicle on its API port (`gcs[i]`, target system i + 1), a raw listener on the shared GCS
    port (`heartbeats`: the system ids heard there), and the plant's ground truth."""

    def __init__(self, n, speed="max", plant_args=(), fc_args=(), ready=True, **cfg):
        from groundstation.launcher import free_udp_ports
        import threading
        self.n = n
        self.truth = TruthListener()
        self.gcs_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.gcs_sock.bind(("127.0.0.1", 0))
        self.gcs_sock.settimeout(0.2)
        self.heartbeats: set[int] = set()
        self._stop = threading.Event()
        self._listener = threading.Thread(target=self._listen, daemon=True)
        self._listener.start()
        self.gcs = []
        self.sitl = None
        self.log_path = Path(tempfile.mkstemp(prefix="fleet-", suffix=".log")[1])
        self._log = open(self.log_path, "w")
        try:
            for _ in range(5):                 # the API ports are consecutive: bind them all
                base = free_udp_ports(n)
                try:
                    for i in range(n):
                        self.gcs.append(Gcs(f"udpin:127.0.0.1:{base + i}", target=i + 1))
                    break
                except OSError:
                    for g in self.gcs:
                        g.close()
                    self.gcs = []
            self.cfg = SitlConfig(speed=speed, vehicles=n, gcs_port=self.gcs_sock.getsockname()[1],
                                  api_port=base, sim_port=free_udp_ports(n), truth_port=self.truth.port,
                                  plant_args=list(plant_args), fc_args=list(fc_args), **cfg)
            self.sitl = Sitl(self.cfg, log=self._log)
            self.sitl.start()
            why = self.sitl.wait_ready(60.0)
            if why:
                raise RuntimeError(f"the fleet did not start: {why}\n{self.log()}")
            for g in self.gcs:
                g.wait_heartbeat(10.0)
            if ready:
                for g in self.gcs:
                    g.wait_for(lambda m: m.onboard_control_sensors_health & PREARM, "SYS_STATUS", timeout=60.0)
        except BaseException:
            self.close()
            raise

    def _listen(self):
        from pymavlink.dialects.v20 import common as mavlink
        mav = mavlink.MAVLink(None)
        mav.robust_parsing = True
        while not self._stop.is_set():
            try:
                data, _ = self.gcs_sock.recvfrom(65535)
            except OSError:
                continue
            for m in mav.parse_buffer(data) or []:
                if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
                    self.heartbeats.add(m.get_srcSystem())
            mav.buf, mav.buf_index = bytearray(), 0

    def log(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text()

    def close(self):
        try:
            if self.sitl is not None:
                self.sitl.stop()
        finally:
            for g in self.gcs:
                g.close()
            self._stop.set()
            self._listener.join(2.0)
            self.gcs_sock.close()
            self.truth.close()
            self._log.close()
