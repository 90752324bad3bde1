"""What link-quality displays and log tools see: consecutive sequence numbers on a link, and a
flight's tlog that pymavlink's own tools read (mavloss.py, mavparms.py, mavmission.py)."""
import re
import subprocess
import sys
from pathlib import Path

import pytest

from pymavlink.dialects.v20 import common as M
from flightstack.control.gains import load_preset
from flightstack.params import build_registry
from tests.sitl_harness import run_cli

N_PARAMS = len(build_registry(load_preset("iris"), "smc-aladrc"))

pytestmark = pytest.mark.slow
BIN = Path(sys.executable).parent


def test_1000_consecutive_frames_on_a_link_have_consecutive_sequence_numbers(pair):
    g = pair.gcs
    with g.lock:
        n = g.count
    # streams, command ACKs, a parameter list and requested messages, all interleaved
    assert g.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 1e6 / 100) == 0
    params = g.param_list()
    assert g.request(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION).uid != 0
    for _ in range(30):
        g.wait_sim(1.0)
        with g.lock:
            frames = g._since(n)
        if len(frames) >= 1200:
            break
    assert len(frames) >= 1200 and len(params) > 90
    types = {m.get_type() for m in frames}
    assert {"PARAM_VALUE", "COMMAND_ACK", "AUTOPILOT_VERSION", "ATTITUDE", "HEARTBEAT"} <= types
    seqs = [m.get_seq() for m in frames]
    gaps = [(i, a, b) for i, (a, b) in enumerate(zip(seqs, seqs[1:])) if (b - a) % 256 != 1]
    assert not gaps, f"{len(gaps)} breaks in {len(seqs)} frames, first {gaps[:5]}"


def _tool(name: str, *args, cwd: Path) -> str:
    r = subprocess.run([sys.executable, str(BIN / name), *args], cwd=cwd, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    return r.stdout


def test_a_flight_tlog_has_no_loss_and_holds_the_parameters_and_the_mission(tmp_path):
    out = tmp_path / "out"
    r = run_cli("-m", "groundstation.fly", "missions/square.plan", "--launch", "--speed", "max", "--quiet",
                "--no-plots", "--out", str(out), timeout=180)
    assert r.returncode == 0, r.stderr
    tlog = out / "flight.tlog"
    loss = _tool("mavloss.py", str(tlog), cwd=tmp_path)
    m = re.search(r"Total: (\d+) packets, (\d+) lost ([\d.]+)%", loss)
    assert m, loss
    assert int(m.group(1)) > 5000 and int(m.group(2)) == 0, loss
    parms = _tool("mavparms.py", str(tlog), cwd=tmp_path).splitlines()
    names = {line.split()[0] for line in parms if line.strip()}
    assert len(names) == N_PARAMS and {"MIS_TRAJ", "NAV_DLL_ACT", "ADRC_X_KP", "EKF2_GPS_DELAY"} <= names
    _tool("mavmission.py", "--output", str(tmp_path / "mission.txt"), str(tlog), cwd=tmp_path)
    lines = (tmp_path / "mission.txt").read_text().splitlines()
    from quadcommon.missionfile import load_mission
    plan = load_mission(Path(__file__).resolve().parents[1] / "missions" / "square.plan")
    assert lines[0].startswith("QGC WPL 110")
    assert [int(x.split("\t")[3]) for x in lines[1:]] == [it.command for it in plan.items]
