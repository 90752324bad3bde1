"""The flight controller: SMC&A-LADRC cascade, commander, missions, parameters and MAVLink links.

`flightstack.control` is pure math (no clock, no I/O). Only the link modules import pymavlink.
It never imports `sitl`: everything it knows of the vehicle arrives as MAVLink.
"""
