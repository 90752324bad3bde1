"""Small helpers that both processes need: frames, geodesy, airframe data, config readers, and
PX4's multi-vehicle instance map (`instances`).

Neither `flightstack` nor `sitl` imports the other; both import this package. It does no I/O
beyond reading the data files it is asked to read, and imports neither pymavlink nor socket,
except `fastmav`, the sim link's codec, which derives its tables from pymavlink (no I/O either).
"""
