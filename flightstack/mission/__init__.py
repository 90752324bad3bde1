"""Missions in the flight controller: the executor that turns items into references (pure), and
the spline it uses for timed-spline missions. The protocol lives in flightstack/mavlink/mission.py."""
