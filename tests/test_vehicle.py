"""The flight controller's vehicle logic (commander, navigator, missions, offboard) flying the
plant in one process, in simulated time, no sockets. Bands over simulated time."""
import math

import numpy as np
import pytest

from closedloop.cases import spiral
from closedloop.vehicle import InProcessMission, InProcessVehicle
from flightstack.commander import WallFacts
from flightstack.events import ItemReached
from flightstack.events import Result
from flightstack.modes import Mode
from flightstack.inputs import TruthSample
from flightstack.offboard import Setpoint
from quadcommon import mission as mi
from quadcommon.frames import enu_to_ned


def armed_and_airborne(alt=2.5):
    v = InProcessVehicle()
    v.run_for(0.5)
    c = v.core.commander
    assert c.arm(v.t, v.core.state, v.core.readiness()).ok
    assert c.takeoff(v.t, v.core.state, alt).ok
    assert v.run_for(20.0, until=lambda v: c.mode == Mode.HOLD)
    return v, c


def watch(v, seconds, f):
    out = []
    end = v.t + seconds
    while v.t < end:
        v.step()
        out.append(f(v))
    return np.array(out)


def test_takeoff_then_hold_within_12_mm_for_5_s():
    v, c = armed_and_airborne()
    z = watch(v, 5.0, lambda v: v.pos[2])            # the plant's true altitude
    assert np.all(np.abs(z - 2.5) < 0.012), (z.min(), z.max())     # measured: 4.3 mm
    assert c.landed.name == "IN_AIR"


def test_land_then_auto_disarm():
    v, c = armed_and_airborne()
    assert c.set_mode(v.t, v.core.state, Mode.LAND).ok
    assert v.run_for(30.0, until=lambda v: not c.armed)
    assert abs(v.pos[2]) < 0.01
    texts = [e.text for e in v.events]
    assert "Landing detected" in texts and "Disarmed after landing" in texts


def test_rtl_from_a_displaced_position_lands_at_home():
    v, c = armed_and_airborne()
    v.params.set("RTL_RETURN_ALT", 8.0)
    assert c.reposition(v.t, v.core.state, (12.0, -9.0, 4.0), None).ok
    v.run_for(15.0)
    assert math.hypot(v.pos[0] - 12.0, v.pos[1] + 9.0) < 0.2
    assert c.set_mode(v.t, v.core.state, Mode.RTL).ok
    peak = watch(v, 60.0, lambda v: v.pos[2]).max()
    assert not c.armed
    assert math.hypot(v.pos[0], v.pos[1]) < 0.3 and abs(v.pos[2]) < 0.01
    assert 7.8 < peak < 8.3        # it climbed to RTL_RETURN_ALT first


def test_arming_needs_a_gps_fix():
    v = InProcessVehicle()
    v.core.gps = None
    for _ in range(10):
        v.core.tick(v.time_us)
    c = v.core.commander
    v.core.on_truth(TruthSample(0, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
    r = c.arm(0.0, v.core.state, v.core.readiness())
    assert r.result == Result.DENIED and "GPS" in r.reason
    assert not c.armed


def test_preflight_auto_disarm_needs_simulated_and_wall_time():
    v = InProcessVehicle()
    v.run_for(0.5)
    c = v.core.commander
    assert c.arm(v.t, v.core.state, v.core.readiness()).ok
    v.wall = WallFacts(wall_since_arm_s=0.5)     # a fast sim: little wall time has passed
    v.run_for(15.0)
    assert c.armed
    v.wall = WallFacts(wall_since_arm_s=6.0)
    v.run_for(0.1)
    assert not c.armed
    assert any("no takeoff" in e.text for e in v.events)


@pytest.mark.parametrize("action,mode", [(1, Mode.HOLD), (2, Mode.RTL), (3, Mode.LAND)])
def test_gcs_loss_failsafe(action, mode):
    v, c = armed_and_airborne()
    v.params.set("NAV_DLL_ACT", action)
    c.set_mode(v.t, v.core.state, Mode.HOLD)
    v.wall = WallFacts(gcs_lost=True, wall_since_arm_s=100.0)
    v.run_for(0.2)
    assert c.mode == mode
    assert any("GCS connection lost" in e.text for e in v.events)


def _local(e, n, u):
    n_, e_, d = enu_to_ned((e, n, u))
    return n_, e_, d


def wp(e, n, u, hold=0.0, accept=0.0, yaw=math.nan):
    n_, e_, d = _local(e, n, u)
    return mi.MissionItem(mi.NAV_WAYPOINT, mi.FRAME_LOCAL_NED, hold, accept, 0.0, yaw, n_, e_, d)


def test_waypoint_mission_reaches_every_item_and_lands():
    v = InProcessVehicle()
    v.run_for(0.5)
    items = [mi.MissionItem(mi.NAV_TAKEOFF, mi.FRAME_LOCAL_NED, z=-3.0),
             wp(6, 0, 3, hold=1.0, accept=0.3), wp(6, 6, 4, accept=0.3),
             mi.MissionItem(mi.DO_CHANGE_SPEED, mi.FRAME_MISSION, 1.0, 1.5, -1.0),
             wp(0, 6, 3, accept=0.3),
             mi.MissionItem(mi.NAV_LAND, mi.FRAME_LOCAL_NED, x=math.nan, y=math.nan, z=math.nan)]
    m = InProcessMission(v, items, 0)
    assert m.start().ok
    while v.t < 90 and v.core.commander.armed:
        v.step()
    reached = [e.seq for e in v.events if type(e) is ItemReached]
    assert reached == list(range(len(items)))
    assert not v.core.commander.armed
    assert math.hypot(v.pos[0], v.pos[1] - 6.0) < 0.3 and abs(v.pos[2]) < 0.01


def test_timed_step_mission_holds_each_level_within_5_cm():
    v = InProcessVehicle()
    v.run_for(0.5)
    levels = [1.2, 0.2, 3.7]
    items = [mi.MissionItem(mi.NAV_TAKEOFF, mi.FRAME_LOCAL_NED, z=-1.2)] + \
            [wp(x, x, max(x, 0.5), hold=5.0) for x in levels]
    m = InProcessMission(v, items, 1)
    assert m.start().ok
    v.run_for(30.0, until=lambda v: m.behaviour_obj is not None and m.behaviour_obj.phase.value == "timed")
    t0 = m.behaviour_obj.timed.t0
    for k, x in enumerate(levels):
        # the last 1.5 s of each 5 s level
        v.run_for(t0 + 5.0 * k + 3.5 - v.t)
        err = watch(v, 1.5, lambda v, x=x: max(abs(v.pos[0] - x), abs(v.pos[1] - x),
                                               abs(v.pos[2] - max(x, 0.5))))
        assert err.max() < 0.05, (k, err.max())


def test_timed_spline_spiral_tracks_within_5_mm():
    v = InProcessVehicle()
    v.run_for(0.5)
    items = [mi.MissionItem(mi.NAV_TAKEOFF, mi.FRAME_LOCAL_NED, z=-1.8)]
    for k in range(41):
        n, e, d = enu_to_ned(spiral(0.5 * k).pos_enu_m)
        items.append(mi.MissionItem(mi.NAV_WAYPOINT, mi.FRAME_LOCAL_NED, 0.5, 0.0, 0.0, 30.0, n, e, d))
    m = InProcessMission(v, items, 2)
    assert m.start().ok
    v.run_for(30.0, until=lambda v: m.behaviour_obj is not None and m.behaviour_obj.phase.value == "timed")
    t0 = m.behaviour_obj.timed.t0
    v.run_for(t0 + 3.0 - v.t)
    err = watch(v, 16.0, lambda v: np.subtract(v.pos, spiral(v.t - t0).pos_enu_m))
    rmse = math.sqrt((err ** 2).sum(axis=1).mean())
    assert rmse < 0.005, rmse


def test_offboard_tracks_setpoints_and_holds_when_they_stop():
    v, c = armed_and_airborne()
    store = v.core.offboard
    assert c.set_mode(v.t, v.core.state, Mode.OFFBOARD).result == Result.TEMPORARILY_REJECTED
    target = (3.0, -2.0, 4.0)
    store.accept(Setpoint(target, None, None, None, None), 0.0, v.t)
    assert c.set_mode(v.t, v.core.state, Mode.OFFBOARD).ok
    v.run_for(8.0)
    assert np.allclose(v.pos, target, atol=0.05)
    # velocity-only setpoints move the reference
    store.accept(Setpoint(None, (1.0, 0.0, 0.0), None, None, None), 1.0, v.t)
    x0 = v.pos[0]
    v.run_for(3.0)
    assert 2.5 < v.pos[0] - x0 < 3.5


def test_a_non_finite_controller_output_never_reaches_the_motors():
    v, c = armed_and_airborne()
    real = v.core.cascade.update
    calls = {"n": 0}

    def broken(meas, ref):
        calls["n"] += 1
        out = real(meas, ref)
        return [math.nan, out[1], out[2], out[3]] if calls["n"] <= 3 else out

    v.core.cascade.update = broken
    outs = []
    for _ in range(10):
        v.step()
        outs.append(v.core.output.controls)
    assert all(math.isfinite(u) for o in outs for u in o)
    assert v.core.nonfinite_count == 3
    assert any("not finite" in e.text for e in v.events)
    z = watch(v, 3.0, lambda v: v.pos[2])
    assert np.all(np.abs(z - 2.5) < 0.012)           # measured: 4.6 mm after the three resets


def test_scheduler_rates_must_divide_the_tick():
    from flightstack.scheduler import RateError, Scheduler
    s = Scheduler(500.0, {"navigator": 50.0, "slow": 1.0})
    due = []
    for _ in range(20):
        due.append(s.due("navigator"))
        s.advance()
    assert due == [True] + [False] * 9 + [True] + [False] * 9
    with pytest.raises(RateError, match="not an integer divisor"):
        Scheduler(500.0, {"navigator": 30.0})


def test_a_cascade_change_while_armed_is_applied_at_the_next_arming():
    """MC_CASCADE set in flight reads back at once but the cascade in force is kept until the
    vehicle is next armed (it was lost for good: the change was marked handled while armed)."""
    v, c = armed_and_airborne()
    assert v.params.set("MC_CASCADE", 2) is None                 # pid
    v.run_for(1.0)
    assert v.core.kind.value == "smc-aladrc"                     # not in flight
    assert c.set_mode(v.t, v.core.state, Mode.LAND).ok
    assert v.run_for(40.0, until=lambda v: not c.armed)
    assert c.arm(v.t, v.core.state, v.core.readiness()).ok
    v.run_for(0.1)
    assert v.core.kind.value == "pid"
    assert type(v.core.cascade.pos_channels[0]).__name__ == "PidChannel"
    assert c.takeoff(v.t, v.core.state, 2.0).ok
    assert v.run_for(20.0, until=lambda v: c.mode == Mode.HOLD)
    assert abs(v.pos[2] - 2.0) < 0.15                             # and it flies
