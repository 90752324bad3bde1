# Ideal sensors: every reading is the exact model value, the magnetometer and barometer are fresh
# every control tick (rates at or above the control rate), and GPS fixes arrive at 10 Hz with no
# delay. For tests of the control law and for `--no-noise`.
name: none
description: exact readings
mag_rate_hz: 1000
baro_rate_hz: 1000
gps_rate_hz: 10
gps_delay_s: 0.0
