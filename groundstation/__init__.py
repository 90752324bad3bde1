"""The ground-station side: the SITL launcher, a pymavlink client for scripts and tests, mission
files and the mission flying tool. It talks to the vehicle only over MAVLink, like any GCS."""
