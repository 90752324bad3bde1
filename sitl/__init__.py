"""The plant: a simulated quadrotor that owns simulated time.

`sitl.dynamics`, `sitl.motors`, `sitl.disturbances` and `sitl.plant` are pure (no I/O, no clock)
and never import `flightstack`. The process shell (`python -m sitl`) adds the MAVLink sim link
and wall-clock pacing at its edge.
"""
