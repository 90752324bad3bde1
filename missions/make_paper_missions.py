#!/usr/bin/env python3
"""Regenerate the paper's mission files from its equations, so that they are reproducible:

    spiral.yaml       eq. 37, sampled every 0.5 s for 20 s, flown as timed-spline
    spiral-wind.yaml  the same in eq. 38 wind (x0.1)
    step.yaml         eq. 39, flown as timed-step, with the step disturbance at mission time 12 s

    python missions/make_paper_missions.py            # rewrite the files next to this script
    python missions/make_paper_missions.py --check    # exit 1 if a committed file differs

Positions are local ENU (x east, y north, z up) in metres, as the paper's figures and the mission
YAML use. The formulas restate closedloop.cases (which needs the flight stack on the path);
tests/test_missionfile.py checks the two agree. Standard library only.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
HEADER = "# Generated from the paper's equations by missions/make_paper_missions.py: edit that.\n"

# eq. 37
SPIRAL_DURATION_S = 20.0
SPIRAL_SAMPLE_S = 0.5
SPIRAL_LAST_HOLD_S = 2.0     # hold the end point a little before the mission ends
SPIRAL_YAW_DEG = 60.0

SPIRAL_START_AT_S = 20.0     # simulated time of t = 0 of the spiral: known in advance, so the flight
                             # can be measured against eq. 37 itself (the EKF is ready at about 11 s)

# eq. 39
STEP_LEVELS_M = (1.2, 0.2, 3.7)
STEP_HOLD_S = 5.0
STEP_START_AT_S = 25.0       # simulated time at which the timed sequence starts (after the EKF is
                             # ready, about 11 s, takeoff and the flight to the first item)
STEP_DISTURBANCE_T_S = 12.0  # mission time of the 2 m/s^2 step disturbance
STEP_DISTURBANCE_ACCEL = (2, 0, 0)


def spiral_pos(t: float) -> tuple[float, float, float]:
    """Eq. 37: x = 0.8 cos(0.6t), y = 0.5 sin(0.3t), z = 1.8 + 0.8t (ENU m, t in s)."""
    return (0.8 * math.cos(0.6 * t), 0.5 * math.sin(0.3 * t), 1.8 + 0.8 * t)


def num(v: float) -> str:
    """A number to 0.1 mm, written the shortest way (no "-0", no trailing ".0")."""
    s = repr(round(v, 4) + 0.0)
    return s[:-2] if s.endswith(".0") else s


def commented(line: str, comment: str) -> str:
    return f"{line:<22}# {comment}\n"


def spiral_text(wind: bool) -> str:
    n = round(SPIRAL_DURATION_S / SPIRAL_SAMPLE_S)
    lines = [
        HEADER,
        "# The paper's spiral, eq. 37: x = 0.8 cos(0.6t), y = 0.5 sin(0.3t), z = 1.8 + 0.8t (ENU m),\n",
        f"# yaw {SPIRAL_YAW_DEG:g} deg, for {SPIRAL_DURATION_S:g} s, sampled every {SPIRAL_SAMPLE_S:g} s. "
        "timed-spline (MIS_TRAJ 2) flies a smooth\n",
        "# spline through the samples at t_k = the sum of the holds before item k, and feeds its\n",
        "# velocity and acceleration forward to the controller. Then it lands where it ends.\n",
    ]
    if wind:
        lines.append("# The world blows the paper's eq. 38 gusts, scaled by 0.1 (at full scale the x\n"
                     "# term alone exceeds what the airframe can produce; see README).\n")
    lines += [
        f"name: {'spiral-wind' if wind else 'spiral'}\n",
        f"description: eq. 37 spiral{' in eq. 38 wind x0.1' if wind else ''}, "
        f"{SPIRAL_DURATION_S:g} s, as a timed spline\n",
        "trajectory: timed-spline\n",
        "frame: local\n",
        commented(f"start_at_s: {num(SPIRAL_START_AT_S)}", "t = 0 of eq. 37 is this simulated time"),
        commented("takeoff_alt_m: 1.8", "climb to the spiral's start height above home first"),
        commented(f"default_yaw_deg: {SPIRAL_YAW_DEG:g}",
                  "ENU; the takeoff gets it too, so the spiral starts on heading"),
    ]
    if wind:
        lines.append("disturbance: {type: eq38, scale: 0.1}\n")
    lines.append("items:\n")
    for k in range(n + 1):
        t = k * SPIRAL_SAMPLE_S
        hold = SPIRAL_LAST_HOLD_S if k == n else SPIRAL_SAMPLE_S
        pos = ", ".join(num(v) for v in spiral_pos(t))
        lines.append(f"  - {{pos: [{pos}], hold_s: {num(hold)}}}   # t = {t:g} s\n")
    lines.append("  - {type: land}\n")
    return "".join(lines)


def step_text() -> str:
    t_world = STEP_START_AT_S + STEP_DISTURBANCE_T_S
    lines = [
        HEADER,
        "# The paper's step reference, eq. 39, on all three axes (ENU m): 1.2 for 0 <= t < 5 s,\n",
        "# 0.2 for 5 <= t < 10 s, 3.7 for 10 <= t < 15 s of mission time t, then land.\n",
        "#\n",
        f"# Two clocks. The timed sequence starts at start_at_s = {STEP_START_AT_S:g} s of simulated time\n",
        "# (MIS_START_T; by then the vehicle has taken off and reached the first item), so mission\n",
        f"# time t = simulated time - {STEP_START_AT_S:g} s. Disturbance times are simulated world time "
        "(the\n",
        f"# plant knows nothing of missions): t_s = {t_world:g} is mission time {STEP_DISTURBANCE_T_S:g} s, "
        "where the paper\n",
        "# applies its 2 m/s^2 step disturbance (on x, the axis its error is reported on).\n",
        "name: step\n",
        "description: eq. 39 steps 1.2 / 0.2 / 3.7 m with a 2 m/s^2 step disturbance at mission time 12 s\n",
        "trajectory: timed-step\n",
        "frame: local\n",
        f"start_at_s: {num(STEP_START_AT_S)}\n",
        "takeoff_alt_m: 1.2\n",
        commented("default_yaw_deg: 0", "ENU: face east, yaw held at 0 as in the paper's case"),
        f"disturbance: {{type: step, t_s: {num(t_world)}, "
        f"accel: [{', '.join(str(a) for a in STEP_DISTURBANCE_ACCEL)}]}}\n",
        "items:\n",
    ]
    for k, level in enumerate(STEP_LEVELS_M):
        t0 = k * STEP_HOLD_S
        pos = ", ".join(num(level) for _ in range(3))
        when = f"t = {t0:g} .. {t0 + STEP_HOLD_S:g} s"
        lines.append(f"  - {{pos: [{pos}], hold_s: {num(STEP_HOLD_S)}}}   # {when}\n")
    lines.append("  - {type: land}\n")
    return "".join(lines)


def render() -> dict[str, str]:
    """File name -> contents of every generated mission."""
    return {"spiral.yaml": spiral_text(wind=False),
            "spiral-wind.yaml": spiral_text(wind=True),
            "step.yaml": step_text()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE, help="directory to write (default: missions/)")
    ap.add_argument("--check", action="store_true", help="compare with the files instead of writing")
    args = ap.parse_args(argv)
    stale = []
    for name, text in render().items():
        path = args.out / name
        if args.check:
            if not path.exists() or path.read_text(encoding="utf-8") != text:
                stale.append(name)
        else:
            path.write_text(text, encoding="utf-8")
    if stale:
        print(f"make_paper_missions: out of date: {', '.join(stale)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
