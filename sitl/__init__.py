"""The plant: simulated quadrotors (one, or a world of several) that own simulated time.

`sitl.dynamics`, `sitl.motors`, `sitl.disturbances`, `sitl.plant` and `sitl.world` are pure (no
I/O, no clock) and never import `flightstack`. The process shell (`python -m sitl`) adds the MAVLink sim link
and wall-clock pacing at its edge.
"""
