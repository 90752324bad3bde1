"""The MAVLink edge of the flight controller: the only modules that import pymavlink.

They translate datagrams into the typed values the flight core understands, and the core's
state into messages. Frames convert here, through quadcommon.frames (MAVLink is NED/FRD).
"""
