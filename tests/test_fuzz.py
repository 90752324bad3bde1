"""Issue 9: a seeded fuzz campaign against the real pair (groundstation/fuzz.py). At least
20,000 well-formed frames of every message type of the common dialect with hostile values, and
every MAV_CMD with 12 hostile parameter patterns over COMMAND_LONG and COMMAND_INT, sent to the
flight controller's GCS link. Afterwards both processes are alive and heartbeating, no
parameter is non-finite or out of range, the mission is intact, the vehicle never armed, and
nothing in either process's output is a traceback.

The larger campaign (200,000 frames): `scripts/bench --fuzz`, or
`python -m groundstation.fuzz --port PORT` against a running pair. FUZZ_FRAMES sets the size of
this one (default 20,000)."""
import math
import os
import struct

import pytest

from flightstack.control.gains import load_preset
from flightstack.params import build_registry
from groundstation.client import param_value
from groundstation import fuzz
from groundstation.missionclient import download, upload
from pymavlink.dialects.v20 import common as mavlink
from quadcommon import mission as mi
from tests.test_params_offboard import fetch_all

pytestmark = pytest.mark.slow
M = mavlink
FRAMES = int(os.environ.get("FUZZ_FRAMES", "20000"))
SEED = 2024


def f32(v):
    return struct.unpack("<f", struct.pack("<f", v))[0]


def test_a_fuzz_campaign_leaves_the_pair_flying_its_parameters_in_range_and_its_mission_intact(pair):
    g = pair.gcs
    mission = [mi.MissionItem(mi.NAV_WAYPOINT, mi.FRAME_LOCAL_NED, 0, 0.5, 0, math.nan, float(k), 2.0, -3.0)
               for k in range(5)]
    upload(g, mission)
    reg = build_registry(load_preset("iris"), "smc-aladrc")
    types = {}
    grams, frames = fuzz.build(SEED, FRAMES, [d.name for d in reg.defs], types)
    assert len(types) == len(M.mavlink_map) and min(types.values()) >= FRAMES // len(M.mavlink_map) - 1, types
    assert frames >= FRAMES + len(fuzz.COMMANDS) * 12 * 2
    n = g.count
    stats = fuzz.campaign(("127.0.0.1", pair.ports()["fc_gcs1"]), grams)
    assert stats["probes"] == math.ceil(len(grams) / fuzz.WINDOW)          # every window was handled

    assert pair.sitl.died() is None, pair.log()
    t = g.sim_time
    g.wait_for(lambda m: g.sim_time > t + 1.0, "HEARTBEAT", timeout=10)   # alive and heartbeating
    got = fetch_all(g)
    assert len(got) == len(reg.defs)
    for m in got.values():
        d = reg.definition(m.param_id)
        v = param_value(m)                         # INT32 parameters travel byte-wise (PX4's way)
        assert math.isfinite(v) and f32(d.lo) <= v <= f32(d.hi), (m.param_id, v)
    assert len(download(g)) == len(mission)
    assert [(it.x, it.y) for it in download(g)] == [(float(k), 2.0) for k in range(5)]
    with g.lock:
        beats = [m for m in list(g.messages)[max(0, n - (g.count - len(g.messages))):] if m.get_type() == "HEARTBEAT"]
    assert beats and not any(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED for m in beats)
    assert "Traceback" not in pair.log(), pair.log()[-3000:]
