"""scripts/fly: fly a mission file through the vehicle's MAVLink interface, as a ground station.

    scripts/fly missions/spiral.yaml --launch --speed max --out out/spiral

Loads and checks the mission (.yaml, .plan or .waypoints), optionally launches the SITL pair
(handing the plant the mission's disturbance), sets the mission's parameters (MIS_TRAJ, ...),
uploads it over the mission protocol, starts it (MAV_CMD_MISSION_START arms the vehicle), shows
progress, and afterwards writes flight.tlog, telemetry.csv, metrics.json and PNG plots. Exits 0
when the mission completed, 1 when it did not (saying why), 2 for a bad file or arguments.
"""
from __future__ import annotations

import csv
import json
import math
import sys
import time
from pathlib import Path

from quadcommon import mission as mi
from quadcommon.config import ConfigError, load_file
from quadcommon.frames import ned_to_enu
from quadcommon.missionfile import describe, load_mission
from groundstation.client import Gcs, mavlink
from groundstation.launcher import Sitl, SitlConfig, free_udp_port
from groundstation.missionclient import MissionError, upload

PROG = "scripts/fly"
M = mavlink
FAST_STREAMS = {M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50.0, M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 50.0,
                M.MAVLINK_MSG_ID_ATTITUDE: 50.0, M.MAVLINK_MSG_ID_DEBUG_VECT: 10.0,
                M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 10.0}
STATE_COMPLETE = 5


class FlightFailed(RuntimeError):
    pass


def say(msg: str, quiet: bool = False) -> None:
    if not quiet:
        print(msg, flush=True)


def mission_duration(plan) -> float:
    """A rough upper bound of the flying time (s), for the timeout."""
    holds = sum(it.param1 for it in plan.items if it.command in (mi.NAV_WAYPOINT, mi.NAV_LOITER_TIME))
    return holds + 15.0 * len([it for it in plan.items if it.command in mi.NAV_COMMANDS]) + 60.0


def set_params(gcs: Gcs, params: dict, quiet: bool) -> None:
    for name, value in params.items():
        for _ in range(3):
            try:
                got = gcs.param_set(name, float(value))
                break
            except TimeoutError:
                continue
        else:
            raise FlightFailed(f"no answer setting parameter {name}")
        if not math.isclose(got, float(value), rel_tol=1e-6, abs_tol=1e-6):
            raise FlightFailed(f"the vehicle refused {name} = {value:g} (kept {got:g})")
    if params:
        say(f"set {', '.join(f'{k}={v:g}' for k, v in params.items())}", quiet)


def fly(gcs: Gcs, plan, quiet: bool, timeout_s: float, ready_timeout_s: float = 30.0) -> dict:
    """Upload, start and follow the mission; returns what happened (raises FlightFailed)."""
    try:
        gcs.wait_heartbeat(ready_timeout_s)
    except TimeoutError:
        raise FlightFailed(f"no heartbeat from the vehicle within {ready_timeout_s:g} s") from None
    try:
        gcs.wait_for(lambda m: m.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK,
                     "SYS_STATUS", timeout=ready_timeout_s)
    except TimeoutError:
        texts = "; ".join(gcs.statustexts[-2:])
        raise FlightFailed(f"the vehicle did not report ready to arm within {ready_timeout_s:g} s"
                           + (f" ({texts})" if texts else "")) from None
    for msg_id, hz in FAST_STREAMS.items():
        gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)
    set_params(gcs, {"MIS_TRAJ": plan.mis_traj, **plan.params}, quiet)
    for attempt in range(3):
        try:
            t0 = time.monotonic()
            upload(gcs, plan.items)
            say(f"uploaded {len(plan.items)} items in {time.monotonic() - t0:.2f} s", quiet)
            break
        except MissionError as exc:
            if exc.result is not None or attempt == 2:
                raise FlightFailed(f"mission upload failed: {exc}") from None
    with gcs.lock:
        start = gcs.count
    r = gcs.command(M.MAV_CMD_MISSION_START, 0, len(plan.items) - 1)
    if r != M.MAV_RESULT_ACCEPTED:
        time.sleep(0.2)
        raise FlightFailed(f"mission start refused ({r}): {'; '.join(gcs.statustexts[-3:])}")
    t_start = gcs.sim_time
    say(f"mission started at t={t_start:.1f} s", quiet)
    reached: dict[int, float] = {}
    last_texts = len(gcs.statustexts)
    end_wall = time.monotonic() + timeout_s
    sim_limit = t_start + mission_duration(plan) * 3.0
    ends_on_ground = plan.items[-1].command in (mi.NAV_LAND, mi.NAV_RETURN_TO_LAUNCH)
    complete = False
    n = start
    last_status = 0.0
    while True:
        with gcs.lock:
            new = gcs._since(n)
            n = gcs.count
            texts = gcs.statustexts[last_texts:]
            last_texts = len(gcs.statustexts)
        for m in new:
            t = m.get_type()
            if t == "MISSION_ITEM_REACHED" and m.seq not in reached:
                reached[m.seq] = gcs.sim_time
                say(f"  t={gcs.sim_time:7.2f} s  reached item {m.seq}/{len(plan.items) - 1}", quiet)
            elif t == "MISSION_CURRENT" and m.mission_state == STATE_COMPLETE:
                complete = True
        for text in texts:
            say(f"  vehicle: {text}", quiet)
        if complete and (not ends_on_ground or not gcs.armed):
            break
        if not gcs.armed and gcs.sim_time > t_start + 2.0 and not complete:
            raise FlightFailed(f"the vehicle disarmed at t={gcs.sim_time:.1f} s before the mission finished")
        if gcs.sim_time > sim_limit:
            raise FlightFailed(f"the mission did not finish within {sim_limit - t_start:.0f} s of simulated time")
        if time.monotonic() > end_wall:
            raise FlightFailed(f"the mission did not finish within {timeout_s:.0f} s of wall time")
        if time.monotonic() - last_status > 1.0 and not quiet:
            last_status = time.monotonic()
            p = gcs.position_ned()
            if p is not None:
                e, nn, u = ned_to_enu(p)
                print(f"  t={gcs.sim_time:7.2f} s  mode {gcs.mode:8s} pos ENU ({e:6.2f}, {nn:6.2f}, {u:6.2f}) m",
                      flush=True)
        with gcs.lock:
            gcs.lock.wait(0.05)
    say(f"mission complete at t={gcs.sim_time:.1f} s ({len(reached)}/{len(plan.items)} items reached"
        + (", landed and disarmed)" if ends_on_ground else ")"), quiet)
    return dict(t_start=t_start, t_end=gcs.sim_time, reached=reached, complete=complete,
                disarmed=not gcs.armed)


# -- telemetry and metrics ---------------------------------------------------------------------
def samples(gcs: Gcs, since: int = 0):
    """Aligned rows: actual (LOCAL_POSITION_NED) and reference (POSITION_TARGET_LOCAL_NED) at the
    same simulated times, in ENU, with the latest attitude, LESO estimates and motor outputs."""
    with gcs.lock:
        ms = gcs._since(since)
    ref = {}
    for m in ms:
        if m.get_type() == "POSITION_TARGET_LOCAL_NED":
            ref[m.time_boot_ms] = m
    rows = []
    att = leso = motors = None
    for m in ms:
        t = m.get_type()
        if t == "ATTITUDE":
            att = m
        elif t == "DEBUG_VECT" and m.name == "LESO_NED":
            leso = m
        elif t == "SERVO_OUTPUT_RAW":
            motors = m
        elif t == "LOCAL_POSITION_NED":
            r = ref.get(m.time_boot_ms)
            pos = ned_to_enu((m.x, m.y, m.z))
            vel = ned_to_enu((m.vx, m.vy, m.vz))
            rp = ned_to_enu((r.x, r.y, r.z)) if r is not None else (math.nan,) * 3
            row = dict(t_s=m.time_boot_ms / 1000.0, x_m=pos[0], y_m=pos[1], z_m=pos[2],
                       vx_m_s=vel[0], vy_m_s=vel[1], vz_m_s=vel[2],
                       x_ref_m=rp[0], y_ref_m=rp[1], z_ref_m=rp[2])
            if att is not None:
                row.update(roll_deg=math.degrees(att.roll), pitch_deg=math.degrees(att.pitch),
                           heading_deg=math.degrees(att.yaw) % 360.0)
            if leso is not None:
                d = ned_to_enu((leso.x, leso.y, leso.z))
                row.update(leso_x_m_s2=d[0], leso_y_m_s2=d[1], leso_z_m_s2=d[2])
            if motors is not None:
                for i in range(4):
                    row[f"motor{i + 1}_pwm"] = getattr(motors, f"servo{i + 1}_raw")
            rows.append(row)
    return rows


def tracking_window(plan, flight: dict, settle_s: float) -> tuple[float, float]:
    """From the first item after the takeoff (plus settle_s) to the end of the last position
    item's hold: the part of the flight that tracks the mission's reference."""
    reached = flight["reached"]
    items = plan.items
    pos_items = [k for k, it in enumerate(items) if it.command in (mi.NAV_WAYPOINT, mi.NAV_LOITER_TIME)]
    if not pos_items or pos_items[0] not in reached:
        return flight["t_start"], flight["t_end"]
    first, last = pos_items[0], pos_items[-1]
    t0 = reached[first] + settle_s
    # a spline's reference ends at its last point; what follows is the stop, not tracking
    hold = 0.0 if plan.trajectory == "timed-spline" else items[last].param1
    t1 = reached.get(last, flight["t_end"]) + hold
    return t0, max(t0, t1)


def metrics(plan, flight: dict, rows: list, settle_s: float) -> dict:
    t0, t1 = tracking_window(plan, flight, settle_s)
    win = [r for r in rows if t0 <= r["t_s"] <= t1 and not math.isnan(r["x_ref_m"])]
    out = dict(mission=plan.name, source=plan.source, trajectory=plan.trajectory, items=len(plan.items),
               completed=flight["complete"], disarmed=flight["disarmed"],
               t_start_s=flight["t_start"], t_end_s=flight["t_end"],
               reached={str(k): round(v, 3) for k, v in sorted(flight["reached"].items())},
               window_s=[round(t0, 3), round(t1, 3)], samples=len(win))
    if win:
        err = [(r["x_m"] - r["x_ref_m"], r["y_m"] - r["y_ref_m"], r["z_m"] - r["z_ref_m"]) for r in win]
        n = len(err)
        rmse = [math.sqrt(sum(e[i] ** 2 for e in err) / n) for i in range(3)]
        out["rmse_m"] = dict(x=rmse[0], y=rmse[1], z=rmse[2], norm=math.sqrt(sum(v * v for v in rmse)))
        out["max_err_m"] = dict(x=max(abs(e[0]) for e in err), y=max(abs(e[1]) for e in err),
                                z=max(abs(e[2]) for e in err),
                                norm=max(math.sqrt(e[0] ** 2 + e[1] ** 2 + e[2] ** 2) for e in err))
    if plan.trajectory == "timed-step":
        out["levels"] = level_metrics(plan, flight, rows)
    return out


def level_metrics(plan, flight, rows) -> list:
    """For each step level: the largest error over the last 40 % of its hold (settled?)."""
    out = []
    reached = flight["reached"]
    for k, it in enumerate(plan.items):
        if it.command != mi.NAV_WAYPOINT or k not in reached:
            continue
        t_end = reached[k] + it.param1
        t_from = t_end - 0.4 * it.param1
        target = ned_to_enu((it.x, it.y, it.z)) if it.frame == mi.FRAME_LOCAL_NED else None
        win = [r for r in rows if t_from <= r["t_s"] <= t_end]
        if target is None or not win:
            continue
        worst = max(max(abs(r["x_m"] - target[0]), abs(r["y_m"] - target[1]), abs(r["z_m"] - target[2]))
                    for r in win)
        out.append(dict(seq=k, target_m=list(target), from_s=round(t_from, 3), to_s=round(t_end, 3),
                        max_err_m=worst))
    return out


def write_csv(path: Path, rows: list) -> None:
    if not rows:
        path.write_text("")
        return
    keys = []
    for r in rows:
        for k in r:
            if k not in keys:
                keys.append(k)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)


def plots(out: Path, plan, rows: list, m: dict) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    made = []
    if not rows:
        return made
    t = [r["t_s"] for r in rows]
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    ax.plot([r["x_ref_m"] for r in rows], [r["y_ref_m"] for r in rows], [r["z_ref_m"] for r in rows],
            "k--", lw=1, label="reference")
    ax.plot([r["x_m"] for r in rows], [r["y_m"] for r in rows], [r["z_m"] for r in rows], "tab:red", lw=1,
            label="flown")
    ax.set_xlabel("x east (m)"); ax.set_ylabel("y north (m)"); ax.set_zlabel("z up (m)")
    ax.set_title(f"{plan.name}: trajectory (ENU)")
    ax.legend(fontsize=8)
    fig.tight_layout(); fig.savefig(out / "trajectory.png", dpi=110); plt.close(fig)
    made.append(out / "trajectory.png")
    fig, axs = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
    for i, a in enumerate("xyz"):
        axs[i].plot(t, [r[f"{a}_ref_m"] for r in rows], "k--", lw=1, label="reference")
        axs[i].plot(t, [r[f"{a}_m"] for r in rows], "tab:red", lw=1, label="flown")
        axs[i].set_ylabel(f"{a} (m)")
    axs[3].plot(t, [1000 * math.sqrt((r["x_m"] - r["x_ref_m"]) ** 2 + (r["y_m"] - r["y_ref_m"]) ** 2 +
                                     (r["z_m"] - r["z_ref_m"]) ** 2) for r in rows], "tab:blue", lw=1)
    axs[3].set_ylabel("|error| (mm)")
    for a in axs:
        a.axvspan(*m["window_s"], color="0.9", zorder=-1)
    axs[0].legend(fontsize=8); axs[-1].set_xlabel("simulated time (s)")
    axs[0].set_title(f"{plan.name}: tracking (shaded: the metrics window)")
    fig.tight_layout(); fig.savefig(out / "tracking.png", dpi=110); plt.close(fig)
    made.append(out / "tracking.png")
    if any("leso_x_m_s2" in r for r in rows):
        fig, ax = plt.subplots(figsize=(8, 3))
        for a in "xyz":
            ax.plot(t, [r.get(f"leso_{a}_m_s2", math.nan) for r in rows], lw=1, label=a)
        ax.set_ylabel("LESO disturbance (m/s²)"); ax.set_xlabel("simulated time (s)"); ax.legend(fontsize=8)
        fig.tight_layout(); fig.savefig(out / "leso.png", dpi=110); plt.close(fig)
        made.append(out / "leso.png")
    return made


# -- the command line ------------------------------------------------------------------------
def parse(argv):
    from quadcommon.cli import Parser, positive_float, speed
    from flightstack.control.cascade import CASCADES
    p = Parser(prog=PROG, description="Fly a mission file (.yaml, .plan, .waypoints) through the "
               "vehicle's MAVLink interface and record what happened.")
    p.add_argument("mission", help="mission file")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--connect", default=None, metavar="URL",
                   help="the vehicle's link, e.g. udpin:127.0.0.1:14540 (the default)")
    g.add_argument("--launch", action="store_true", help="start the SITL pair first (and stop it after)")
    p.add_argument("--speed", default="1", type=speed, help="with --launch: 1 (default), N, or max")
    p.add_argument("--airframe", default="iris", help="with --launch (default iris)")
    p.add_argument("--controller", default="smc-aladrc", choices=CASCADES, help="with --launch")
    p.add_argument("--seed", type=int, default=0, help="with --launch")
    p.add_argument("--out", default=None, metavar="DIR", help="output directory (default out/fly/NAME)")
    p.add_argument("--settle", type=float, default=3.0, help="seconds after the first item before metrics count")
    p.add_argument("--timeout", type=positive_float, default=600.0, help="wall seconds before giving up")
    p.add_argument("--ready-timeout", type=positive_float, default=30.0,
                   help="wall seconds to wait for the vehicle to be ready to arm")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--quiet", action="store_true", help="only the summary")
    args = p.parse_args(argv)
    return p, args


def main(argv=None) -> int:
    p, args = parse(sys.argv[1:] if argv is None else argv)
    try:
        plan = load_mission(args.mission)
        if plan.has_disturbance:
            from sitl.disturbances import in_file
            in_file(load_file(args.mission))           # the plant will read it: check it now
    except ConfigError as exc:
        sys.stderr.write(f"{PROG}: error: {exc}\n")
        return 2
    out = Path(args.out or f"out/fly/{plan.name or Path(args.mission).stem}")
    out.mkdir(parents=True, exist_ok=True)
    say(f"{PROG}: {describe(plan)}", args.quiet)
    sitl = None
    url = args.connect or "udpin:127.0.0.1:14540"
    if args.launch:
        gcs = Gcs("udpin:127.0.0.1:0")
        cfg = SitlConfig(speed=args.speed, airframe=args.airframe, controller=args.controller, seed=args.seed,
                         disturbance=args.mission if plan.has_disturbance else None,
                         gcs_port=14550, api_port=gcs.conn.port.getsockname()[1], sim_port=free_udp_port())
        log = open(out / "sitl.log", "w")
        sitl = Sitl(cfg, log=log)
        sitl.start()
        why = sitl.wait_ready(30.0)
        if why:
            sitl.stop()
            gcs.close()
            sys.stderr.write(f"{PROG}: error: SITL did not start: {why} (see {out / 'sitl.log'})\n")
            return 1
        say(f"launched the SITL pair at --speed {args.speed} (log: {out / 'sitl.log'}); "
            f"QGroundControl on udp 14550 can watch", args.quiet)
    else:
        gcs = Gcs(url)
    gcs.record(out / "flight.tlog")
    code = 0
    flight = None
    try:
        flight = fly(gcs, plan, args.quiet, args.timeout, args.ready_timeout)
    except (FlightFailed, TimeoutError) as exc:
        sys.stderr.write(f"{PROG}: mission failed: {exc}\n")
        code = 1
    finally:
        time.sleep(0.1)
        rows = samples(gcs)
        gcs.close()
        if sitl is not None:
            sitl.stop()
    write_csv(out / "telemetry.csv", rows)
    if flight is None:
        flight = dict(t_start=rows[0]["t_s"] if rows else 0.0, t_end=rows[-1]["t_s"] if rows else 0.0,
                      reached={}, complete=False, disarmed=None)
    m = metrics(plan, flight, rows, args.settle)
    (out / "metrics.json").write_text(json.dumps(m, indent=1))
    if not args.no_plots:
        plots(out, plan, rows, m)
    if "rmse_m" in m and plan.trajectory != "timed-step":
        r = m["rmse_m"]
        print(f"{plan.name}: tracking RMSE {1000 * r['norm']:.1f} mm (x {1000 * r['x']:.1f}, y {1000 * r['y']:.1f}, "
              f"z {1000 * r['z']:.1f} mm) over t = {m['window_s'][0]:.1f}..{m['window_s'][1]:.1f} s; "
              f"max {1000 * m['max_err_m']['norm']:.1f} mm")
    for lv in m.get("levels", []):
        print(f"{plan.name}: level {lv['seq']} at {lv['target_m']} m: max error {1000 * lv['max_err_m']:.1f} mm "
              f"over the last 40 % of its hold (t = {lv['from_s']:.1f}..{lv['to_s']:.1f} s)")
    if code == 0:
        print(f"results in {out}/: flight.tlog, telemetry.csv, metrics.json" + ("" if args.no_plots else ", *.png"))
    return code


if __name__ == "__main__":
    sys.exit(main())
