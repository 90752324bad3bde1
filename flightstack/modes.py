"""Flight modes and their PX4 encoding (the "PX4 personality" ground stations key on).

HEARTBEAT.custom_mode = main_mode << 16 | sub_mode << 24 (PX4's px4_custom_mode union, little
endian). Only the modes this vehicle can fly without a manual-control input exist here.

Orbit is PX4's NAVIGATION_STATE_ORBIT, which PX4 reports as main mode POSCTL with sub mode
PX4_CUSTOM_SUB_MODE_POSCTL_ORBIT (commander's get_px4_custom_mode): QGC names that pair
"Orbit"; MAVSDK 4's FlightMode has no orbit and shows it as POSCTL. It is entered with
MAV_CMD_DO_ORBIT, not by a mode change (QGC does not offer it as one either).
"""
from __future__ import annotations

from enum import Enum

# PX4 main modes and AUTO sub modes
MAIN_MANUAL, MAIN_ALTCTL, MAIN_POSCTL, MAIN_AUTO, MAIN_ACRO, MAIN_OFFBOARD, MAIN_STABILIZED = 1, 2, 3, 4, 5, 6, 7
SUB_READY, SUB_TAKEOFF, SUB_LOITER, SUB_MISSION, SUB_RTL, SUB_LAND = 1, 2, 3, 4, 5, 6
SUB_POSCTL_ORBIT = 1                   # POSCTL sub mode


class Mode(Enum):
    """(main, sub, name shown to users)"""
    HOLD = (MAIN_AUTO, SUB_LOITER, "Hold")
    TAKEOFF = (MAIN_AUTO, SUB_TAKEOFF, "Takeoff")
    LAND = (MAIN_AUTO, SUB_LAND, "Land")
    RTL = (MAIN_AUTO, SUB_RTL, "Return")
    MISSION = (MAIN_AUTO, SUB_MISSION, "Mission")
    OFFBOARD = (MAIN_OFFBOARD, 0, "Offboard")
    ORBIT = (MAIN_POSCTL, SUB_POSCTL_ORBIT, "Orbit")

    @property
    def main(self) -> int:
        return self.value[0]

    @property
    def sub(self) -> int:
        return self.value[1]

    @property
    def label(self) -> str:
        return self.value[2]

    @property
    def custom_mode(self) -> int:
        return (self.main << 16) | (self.sub << 24)


_BY_MAIN_SUB = {(m.main, m.sub): m for m in Mode}
_MAIN_NAMES = {MAIN_MANUAL: "Manual", MAIN_ALTCTL: "Altitude", MAIN_POSCTL: "Position",
               MAIN_ACRO: "Acro", MAIN_STABILIZED: "Stabilized"}


def mode_from_px4(main: int, sub: int) -> Mode | None:
    """The mode a PX4 (main, sub) pair asks for; AUTO with sub 0 means Mission (as PX4 does)."""
    if main == MAIN_AUTO and sub == 0:
        return Mode.MISSION
    if main == MAIN_OFFBOARD:
        return Mode.OFFBOARD
    return _BY_MAIN_SUB.get((main, sub))


def describe_px4(main: int, sub: int) -> str:
    """A readable name for any (main, sub), for refusal messages."""
    m = mode_from_px4(main, sub)
    if m is not None:
        return m.label
    if main in _MAIN_NAMES:
        return _MAIN_NAMES[main]
    return f"main {main} sub {sub}"

