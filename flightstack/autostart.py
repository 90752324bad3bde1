"""--autostart MISSION: fly a mission file with no ground station, starting at a fixed simulated
time, so that CI flights are the same every run. Pure: the process edge loads the file and hands
over the plan; this only decides when to commit and start it."""
from __future__ import annotations

from quadcommon.mission import MissionPlan
from flightstack import limits
from flightstack.core import FlightCore
from flightstack.events import Event, Severity

START_T_S = 1.0


class Autostart:
    def __init__(self, core: FlightCore, plan: MissionPlan, source: str):
        """Sets the plan's parameters (MIS_TRAJ and its own); raises ValueError naming the file
        if the vehicle refuses one, or an item outside the limits of flightstack.limits."""
        self.core = core
        self.plan = plan
        self.source = source
        for seq, item in enumerate(plan.items):
            bad = limits.mission_item(item, core.geo_home)
            if bad:
                raise ValueError(f"{source}: item {seq}: {bad[1]}")
        reg = core.params
        for name, value in {**plan.params, "MIS_TRAJ": plan.mis_traj}.items():
            why = reg.set(name, value)
            if why:
                raise ValueError(f"{source}: params: {why}")
        self.loaded = False
        self.started = False

    def before_tick(self, time_us: int) -> None:
        """Called before the tick at simulated time time_us: the process edge calls it after the
        previous tick's answer, so the readiness it reads is that tick's."""
        if self.started:
            return
        core = self.core
        if not self.loaded:
            core.mission_commit(self.plan.items)
            self.loaded = True
            core.events.append(Event(Severity.INFO, f"Autostart: {len(self.plan.items)} items from "
                                                    f"{self.source}; arming when ready, from t={START_T_S:g} s"))
        if time_us * 1e-6 < START_T_S:
            return
        ready = core.readiness()
        if not (ready.gps_fix and ready.estimate and ready.battery_ok):
            return          # as a ground station waits for "ready to arm"
        self.started = True
        r = core.mission_start(0.0)
        if not r.ok:
            core.events.append(Event(Severity.CRITICAL, f"Autostart failed: {r.reason}"))
