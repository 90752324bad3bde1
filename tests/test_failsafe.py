"""The failsafe module (flightstack/failsafe.py) on its own, each failsafe with its PX4-named
parameter, and the battery and mission failsafes applied by the commander in an in-process
flight."""
import pytest

from closedloop.vehicle import InProcessMission, InProcessVehicle
from flightstack.control.gains import load_preset
from flightstack.failsafe import Facts, Failsafe, Failsafes, Situation
from flightstack.modes import Mode
from flightstack.params import build_registry
from quadcommon import mission as mi

FLYING = Situation(armed=True, flying=True, mode=Mode.MISSION)


def failsafes(**params):
    reg = build_registry(load_preset("iris"), "smc-aladrc")
    for k, v in params.items():
        assert reg.set(k, v) is None
    return Failsafes(reg)


def modes(decisions):
    return [(d.failsafe, d.mode) for d in decisions]


@pytest.mark.parametrize("action,mode", [(0, None), (1, Mode.HOLD), (2, Mode.RTL), (3, Mode.LAND)])
def test_gcs_loss_acts_once_per_loss_with_nav_dll_act(action, mode):
    fs = failsafes(NAV_DLL_ACT=action)
    assert fs.update(Facts(), FLYING) == []
    assert modes(fs.update(Facts(gcs_lost=True), FLYING)) == [(Failsafe.GCS_LOSS, mode)]
    assert fs.update(Facts(gcs_lost=True), FLYING) == []              # once, not every update
    back = fs.update(Facts(), FLYING)
    assert modes(back) == [(Failsafe.GCS_LOSS, None)] and "regained" in back[0].text
    assert modes(fs.update(Facts(gcs_lost=True), FLYING)) == [(Failsafe.GCS_LOSS, mode)]


def test_gcs_loss_on_the_ground_or_disarmed_does_nothing():
    fs = failsafes()
    assert fs.update(Facts(gcs_lost=True), Situation(True, False, Mode.HOLD)) == []
    assert fs.update(Facts(gcs_lost=True), Situation(False, False, Mode.HOLD)) == []


@pytest.mark.parametrize("action,mode", [(0, Mode.HOLD), (1, Mode.HOLD), (3, Mode.RTL), (4, Mode.LAND),
                                         (5, Mode.HOLD)])
def test_offboard_loss_in_offboard_mode_with_com_obl_rc_act(action, mode):
    fs = failsafes(COM_OBL_RC_ACT=action)
    off = Situation(True, True, Mode.OFFBOARD)
    assert fs.update(Facts(offboard_fresh=False), FLYING) == []        # not in offboard: no matter
    d = fs.update(Facts(offboard_fresh=False), off)
    assert modes(d) == [(Failsafe.OFFBOARD_LOSS, mode)] and "offboard setpoints lost" in d[0].text
    assert fs.update(Facts(offboard_fresh=False), off) == []


def test_com_obl_rc_act_refuses_the_manual_modes():
    reg = build_registry(load_preset("iris"), "smc-aladrc")
    assert "must be one of" in reg.set("COM_OBL_RC_ACT", 2)             # Manual: no RC here


@pytest.mark.parametrize("action,critical,emergency", [(0, None, None), (2, Mode.LAND, Mode.LAND),
                                                       (3, Mode.RTL, Mode.LAND)])
def test_battery_levels_with_com_low_bat_act(action, critical, emergency):
    fs = failsafes(COM_LOW_BAT_ACT=action)
    assert fs.update(Facts(battery_remaining=0.5), FLYING) == []
    low = fs.update(Facts(battery_remaining=0.14), FLYING)             # BAT_LOW_THR 0.15
    assert modes(low) == [(Failsafe.BATTERY_LOW, None)] and "Battery low" in low[0].text
    assert modes(fs.update(Facts(battery_remaining=0.06), FLYING)) == [(Failsafe.BATTERY_CRITICAL, critical)]
    assert modes(fs.update(Facts(battery_remaining=0.04), FLYING)) == [(Failsafe.BATTERY_EMERGENCY, emergency)]
    assert fs.update(Facts(battery_remaining=0.04), FLYING) == []


def test_a_mission_replaced_while_flown_holds():
    fs = failsafes()
    assert modes(fs.update(Facts(mission_replaced=True), FLYING)) == [(Failsafe.MISSION_CHANGED, Mode.HOLD)]
    assert fs.update(Facts(mission_replaced=True), Situation(True, True, Mode.HOLD)) == []


def _hover_mission(v):
    items = [mi.MissionItem(mi.NAV_TAKEOFF, mi.FRAME_LOCAL_NED, z=-2.0),
             mi.MissionItem(mi.NAV_WAYPOINT, mi.FRAME_LOCAL_NED, 120.0, x=0.0, y=0.0, z=-2.0)]
    m = InProcessMission(v, items, 0)
    assert m.start().ok
    assert v.run_for(20.0, until=lambda v: v.core.mission.current == 1 and v.pos[2] > 1.9)
    return m


def test_a_live_battery_capacity_change_takes_effect_and_the_failsafe_lands():
    """BAT_CAPACITY applies at once (it was read only at start-up): a small battery, set in
    flight, runs low within seconds, and COM_LOW_BAT_ACT 2 lands the vehicle."""
    v = InProcessVehicle()
    v.run_for(0.5)
    _hover_mission(v)
    b = v.core.battery
    before = b.remaining
    assert v.params.set("COM_LOW_BAT_ACT", 2) is None
    assert v.params.set("BAT_CAPACITY", 100.0) is None     # 100 mAh: about 90 s of hover left
    v.run_for(0.1)
    assert b.capacity_mah == 100.0 and b.remaining < before
    assert v.run_for(120.0, until=lambda v: v.core.commander.mode == Mode.LAND)
    texts = [e.text for e in v.events if hasattr(e, "text")]
    assert any(t.startswith("Battery low") for t in texts) and any("Battery critical" in t for t in texts)
    assert b.remaining < v.params.get("BAT_CRIT_THR")
    assert v.run_for(60.0, until=lambda v: not v.core.commander.armed)


def test_a_live_cell_count_change_takes_effect():
    v = InProcessVehicle()
    v.run_for(0.2)
    volts = v.core.battery.voltage_v
    assert v.params.set("BAT_N_CELLS", 6) is None
    v.run_for(0.1)
    assert v.core.battery.cells == 6 and v.core.battery.voltage_v == pytest.approx(volts * 6 / 4, rel=0.01)


def test_uploading_a_new_mission_in_flight_holds():
    v = InProcessVehicle()
    v.run_for(0.5)
    _hover_mission(v)
    v.core.mission_commit([mi.MissionItem(mi.NAV_WAYPOINT, mi.FRAME_LOCAL_NED, x=5.0, y=0.0, z=-2.0)])
    v.run_for(0.1)
    assert v.core.commander.mode == Mode.HOLD
    assert any("Mission changed in flight" in getattr(e, "text", "") for e in v.events)
