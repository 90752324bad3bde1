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

