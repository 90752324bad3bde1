"""scripts/fly: fly a mission file through the vehicle's MAVLink interface, as a ground station.

    scripts/fly missions/spiral.yaml --launch --speed max --out out/spiral
    scripts/fly A.yaml B.yaml C.yaml --launch --speed max     # one per vehicle of a world of three
    scripts/fly missions/hover.yaml --vehicle 2                # instance 2 of a running world

Loads and checks the mission (.yaml, .plan or .waypoints), optionally launches the SITL pair
(handing the plant the mission's disturbance), sets the mission's parameters (MIS_TRAJ, ...),
uploads it over the mission protocol, starts it (MAV_CMD_MISSION_START arms the vehicle), shows
progress, and afterwards writes flight.tlog, telemetry.csv, metrics.json and PNG plots. Exits 0
when the mission completed, 1 when it did not (saying why), 2 for a bad file or arguments.
"""
from __future__ import annotations

import json
import math
import sys
import threading
import time
from pathlib import Path

from quadcommon import instances
from quadcommon import mission as mi
from quadcommon.config import ConfigError, load_file
from quadcommon.frames import ned_to_enu
from quadcommon.missionfile import describe, find_mission, load_mission
from groundstation.client import Gcs, mavlink, stamp_ms
from groundstation.launcher import Sitl, SitlConfig, free_udp_port
from groundstation.flightlog import samples, write_csv
from groundstation.flightmetrics import metrics
from groundstation.flightplots import plots
from groundstation.missionclient import MissionError, download, upload
from groundstation.truth import TruthListener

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


def set_params(gcs: Gcs, params: dict, quiet: bool, prefix: str = "") -> None:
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
        say(f"{prefix}set {', '.join(f'{k}={v:g}' for k, v in params.items())}", quiet)


def fly(gcs: Gcs, plan, quiet: bool, timeout_s: float, ready_timeout_s: float = 30.0, prefix: str = "") -> dict:
    """Upload, start and follow the mission; returns what happened (raises FlightFailed).
    `prefix` starts every progress line (the vehicle's name, when several fly at once)."""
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
    # the whole parameter list, as MAVProxy fetches it on connecting, so that the tlog holds
    # it for a reviewer (pymavlink's mavparms.py)
    try:
        say(f"{prefix}{len(gcs.param_list())} parameters downloaded", quiet)
    except TimeoutError as exc:
        raise FlightFailed(str(exc)) from None
    set_params(gcs, {"MIS_TRAJ": plan.mis_traj, **plan.params}, quiet, prefix)
    for attempt in range(3):
        try:
            t0 = time.monotonic()
            upload(gcs, plan.items)
            say(f"{prefix}uploaded {len(plan.items)} items in {time.monotonic() - t0:.2f} s", quiet)
            break
        except MissionError as exc:
            if exc.result is not None or attempt == 2:
                raise FlightFailed(f"mission upload failed: {exc}") from None
    # read the mission back: it checks the upload, and puts the items in the tlog
    # (pymavlink's mavmission.py)
    try:
        back = download(gcs)
    except MissionError as exc:
        raise FlightFailed(f"mission download failed: {exc}") from None
    if [it.command for it in back] != [it.command for it in plan.items]:
        raise FlightFailed(f"the vehicle holds {len(back)} items, not the {len(plan.items)} uploaded")
    with gcs.lock:
        start = gcs.count
    r = gcs.command(M.MAV_CMD_MISSION_START, 0, len(plan.items) - 1)
    if r != M.MAV_RESULT_ACCEPTED:
        try:        # the vehicle says why in a STATUSTEXT that follows the ACK
            gcs.wait_for(lambda m: True, "STATUSTEXT", timeout=1.0)
        except TimeoutError:
            pass
        raise FlightFailed(f"mission start refused ({r}): {'; '.join(gcs.statustexts[-3:])}")
    t_start = gcs.sim_time
    say(f"{prefix}mission started at t={t_start:.1f} s", quiet)
    reached: dict[int, float] = {}
    last_texts = len(gcs.statustexts)
    end_wall = time.monotonic() + timeout_s
    sim_limit = t_start + mission_duration(plan) * 3.0
    ends_on_ground = plan.items[-1].command in (mi.NAV_LAND, mi.NAV_RETURN_TO_LAUNCH)
    complete = False
    n = start
    last_status = 0.0
    # The simulated time of the newest timestamped message before each one, in arrival order:
    # an event (MISSION_ITEM_REACHED carries no time) is dated where it came in the stream,
    # not when this loop, which naps, got round to it (up to a third of a second later at
    # --speed max).
    t_stream = t_start
    while True:
        with gcs.lock:
            new = gcs._since(n)
            n = gcs.count
            texts = gcs.statustexts[last_texts:]
            last_texts = len(gcs.statustexts)
        for m in new:
            t = m.get_type()
            tb = stamp_ms(m)
            if tb is not None and tb / 1000.0 > t_stream:
                t_stream = tb / 1000.0
            if t == "MISSION_ITEM_REACHED" and m.seq not in reached:
                reached[m.seq] = t_stream
                say(f"{prefix}  t={t_stream:7.2f} s  reached item {m.seq}/{len(plan.items) - 1}", quiet)
            elif t == "MISSION_CURRENT" and m.mission_state == STATE_COMPLETE:
                complete = True
        for text in texts:
            say(f"{prefix}  vehicle: {text}", quiet)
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
                print(f"{prefix}  t={gcs.sim_time:7.2f} s  mode {gcs.mode:8s} pos ENU ({e:6.2f}, {nn:6.2f}, "
                      f"{u:6.2f}) m", flush=True)
        # A nap, not a wait on the reader's condition: that would wake this thread for every
        # frame (thousands a second at --speed max), and on two cores each wake-up is taken
        # from the SITL pair's polling. 20 ms of wall time is well under a frame of progress.
        time.sleep(0.02)
    say(f"{prefix}mission complete at t={gcs.sim_time:.1f} s ({len(reached)}/{len(plan.items)} items reached"
        + (", landed and disarmed)" if ends_on_ground else ")"), quiet)
    return dict(t_start=t_start, t_end=gcs.sim_time, reached=reached, complete=complete,
                disarmed=not gcs.armed)


# -- the command line ------------------------------------------------------------------------
def parse(argv):
    from quadcommon.cli import Parser, positive_float, speed
    from flightstack.control.cascade import CASCADES
    p = Parser(prog=PROG, description="Fly a mission file (.yaml, .plan, .waypoints) through the "
               "vehicle's MAVLink interface and record what happened.")
    p.add_argument("mission", nargs="+", help="mission file (.yaml, .plan, .waypoints) or a built-in mission's "
                   "name (spiral, spiral-wind, step, hover, square.plan); several fly at once, one per vehicle")
    p.add_argument("--vehicle", type=int, default=0, metavar="I",
                   help="fly on instance I of a running world: its API port 14540 + I, system id I + 1 "
                        "(default 0); with several missions, the first one's")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--connect", default=None, metavar="URL",
                   help="the vehicle's link, e.g. udpin:127.0.0.1:14540 (the default)")
    g.add_argument("--launch", action="store_true", help="start the SITL pair first (and stop it after)")
    p.add_argument("--speed", default="1", type=speed, help="with --launch: 1 (default), N, or max")
    p.add_argument("--airframe", default="iris", help="with --launch (default iris)")
    p.add_argument("--controller", default="smc-aladrc", choices=CASCADES, help="with --launch")
    p.add_argument("--seed", type=int, default=0, help="with --launch")
    p.add_argument("--sensors", default=None, metavar="PROFILE|FILE",
                   help="with --launch: the plant's sensor profile (default: the mission's sensors:, else px4-gz)")
    p.add_argument("--estimator", default=None, choices=("ekf", "truth"),
                   help="with --launch: the flight controller's estimator (default ekf)")
    p.add_argument("--truth-port", type=int, default=None, metavar="PORT",
                   help="without --launch: listen for the plant's ground truth here (sitl-up --truth-port)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output directory (default out/fly/NAME; with several missions out/fly/swarm)")
    p.add_argument("--settle", type=float, default=3.0, help="seconds after the first item before metrics count")
    p.add_argument("--timeout", type=positive_float, default=600.0, help="wall seconds before giving up")
    p.add_argument("--ready-timeout", type=positive_float, default=30.0,
                   help="wall seconds to wait for the vehicle to be ready to arm")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--quiet", action="store_true", help="only the summary")
    args = p.parse_args(argv)
    why = instances.check_instance(args.vehicle)
    if why:
        p.error(f"--vehicle: {why}")
    return p, args


def main(argv=None) -> int:
    p, args = parse(sys.argv[1:] if argv is None else argv)
    try:
        paths = [str(find_mission(m)) for m in args.mission]
        plans = [load_mission(m) for m in paths]
        for path, plan in zip(paths, plans):
            if plan.has_disturbance:
                from sitl.disturbances import in_file
                in_file(load_file(path))           # the plant will read it: check it now
    except ConfigError as exc:
        sys.stderr.write(f"{PROG}: error: {exc}\n")
        return 2
    if len(plans) > 1:
        return fly_several(p, args, paths, plans)
    args.mission = paths[0]
    plan = plans[0]
    if args.launch and args.vehicle:
        p.error("--vehicle names an instance of a running world; --launch with one mission starts a pair")
    out = Path(args.out or f"out/fly/{plan.name or Path(args.mission).stem}")
    out.mkdir(parents=True, exist_ok=True)
    say(f"{PROG}: {describe(plan)}", args.quiet)
    sitl = None
    url = args.connect or f"udpin:127.0.0.1:{instances.api_port(args.vehicle)}"
    truth = None
    if args.launch or args.truth_port:
        truth = TruthListener(args.truth_port or 0)     # the plant's ground truth, to measure against
    if args.launch:
        gcs = Gcs("udpin:127.0.0.1:0")
        cfg = SitlConfig(speed=args.speed, airframe=args.airframe, controller=args.controller, seed=args.seed,
                         disturbance=args.mission if plan.has_disturbance else None,
                         sensors=args.sensors or plan.sensors, estimator=args.estimator,
                         failures=args.mission if plan.failures else None, truth_port=truth.port,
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
        gcs = Gcs(url, target=instances.system_id(args.vehicle))
    gcs.record(out / "flight.tlog")
    code = 0
    flight = None
    try:
        flight = fly(gcs, plan, args.quiet, args.timeout, args.ready_timeout)
    except (FlightFailed, TimeoutError) as exc:
        sys.stderr.write(f"{PROG}: mission failed: {exc}\n")
        code = 1
    finally:
        rows = _last_rows(gcs, truth)
        gcs.close()
        if truth is not None:
            truth.close()
        if sitl is not None:
            sitl.stop()
    report(out, plan, rows, flight, args)
    if code == 0:
        print(f"results in {out}/: flight.tlog, telemetry.csv, metrics.json" + ("" if args.no_plots else ", *.png"))
    return code


def _last_rows(gcs: Gcs, truth) -> list:
    try:        # the telemetry of the last moments (landing, disarm) is still on its way
        gcs.wait_for(lambda m: True, "HEARTBEAT", timeout=1.5)
    except TimeoutError:
        pass
    return samples(gcs, truth=truth)


def report(out: Path, plan, rows: list, flight: dict | None, args, prefix: str = "") -> dict:
    """telemetry.csv, metrics.json and the plots of one flight in `out`, and its figures on
    stdout; returns the metrics."""
    write_csv(out / "telemetry.csv", rows)
    if flight is None:
        flight = dict(t_start=rows[0]["t_s"] if rows else 0.0, t_end=rows[-1]["t_s"] if rows else 0.0,
                      reached={}, complete=False, disarmed=None)
    m = metrics(plan, flight, rows, args.settle)
    (out / "metrics.json").write_text(json.dumps(m, indent=1))
    if not args.no_plots:
        plots(out, plan, rows, m)
    if "rmse_m" not in m and plan.trajectory != "timed-step" and m["window_s"][1] <= m["window_s"][0]:
        print(f"{prefix}{plan.name}: no tracking figures: the mission's holds end before --settle "
              f"({args.settle:g} s after the first item) is over")
    if "rmse_m" in m and plan.trajectory != "timed-step":
        for key, what in (("rmse_true_m", "true position"), ("rmse_m", "estimate")):
            if key in m:
                r, mx = m[key], m[key.replace("rmse", "max_err")]
                print(f"{prefix}{plan.name}: tracking RMSE of the {what} {1000 * r['norm']:.1f} mm (x "
                      f"{1000 * r['x']:.1f}, y {1000 * r['y']:.1f}, z {1000 * r['z']:.1f} mm) over t = "
                      f"{m['window_s'][0]:.1f}..{m['window_s'][1]:.1f} s; max {1000 * mx['norm']:.1f} mm")
    for lv in m.get("levels", []):
        true = f", true position {1000 * lv['max_err_true_m']:.1f} mm" if "max_err_true_m" in lv else ""
        print(f"{prefix}{plan.name}: level {lv['seq']} at {lv['target_m']} m: max error of the estimate "
              f"{1000 * lv['max_err_m']:.1f} mm{true} over the last 40 % of its hold "
              f"(t = {lv['from_s']:.1f}..{lv['to_s']:.1f} s)")
    if "estimation" in m:
        e = m["estimation"]
        parts = [f"{k} {v['rms']:.3g} RMS / {v['max']:.3g} max" for k, v in e.items() if isinstance(v, dict)]
        print(f"{prefix}{plan.name}: estimate minus truth: " + ", ".join(parts))
    return m


# -- several missions at once, one per vehicle of a world ---------------------------------------
def _world_property(p, paths, plans, what: str, value) -> str | None:
    """The one value of a world property (disturbance, sensors) the missions name, or None;
    two different ones are an error (exit 2): a world has one."""
    named = {}
    for path, plan in zip(paths, plans):
        v = value(path, plan)
        if v is not None:
            named.setdefault(v, path)
    if len(named) > 1:
        p.error(f"the missions name different {what} ({', '.join(named.values())}): the vehicles share one world")
    return next(iter(named), None)


def _origins(gcss, homes) -> list[tuple[float, float, float]]:
    """Each vehicle's local origin in the first one's ENU frame: from the homes the plant was
    given (launched here), else from what each vehicle reports (HOME_POSITION: where it armed,
    with that point's local position)."""
    from quadcommon.geodesy import Home
    if homes is not None:
        return list(instances.world_offsets_enu(homes))
    geo = []
    for g in gcss:
        hp = g.latest.get("HOME_POSITION")
        if hp is None:
            geo.append(None)
            continue
        h = Home(hp.latitude * 1e-7, hp.longitude * 1e-7, hp.altitude * 1e-3)
        geo.append(Home(*h.to_global(-hp.x, -hp.y, -hp.z)))          # back to local (0, 0, 0)
    ref = next((h for h in geo if h is not None), None)
    if ref is None:
        return [(0.0, 0.0, 0.0)] * len(gcss)
    return [(0.0, 0.0, 0.0) if h is None else instances.world_offsets_enu((ref, h))[1] for h in geo]


def fly_several(p, args, paths, plans) -> int:
    """One mission per vehicle, flown at the same time: vehicle k = instance --vehicle + k on
    its API port (14540 + instance), or, with --launch, vehicle k of a world of len(plans).
    Writes each vehicle's outputs to OUT/vehicle-<instance>/ and the paths of all to
    OUT/paths.png (in the first vehicle's frame)."""
    from groundstation.flightplots import fleet_plot
    from groundstation.launcher import free_udp_ports
    n, first = len(plans), args.vehicle
    why = instances.check_count(first + n)
    if why:
        p.error(f"{n} missions from vehicle {first}: {why}")
    if args.connect:
        p.error("--connect names one vehicle's link: several missions fly on the API ports 14540 + i")
    if args.launch and first:
        p.error("--vehicle with --launch: the world started here has vehicles 0..N-1")

    def disturbance_of(path, plan):
        if not plan.has_disturbance:
            return None
        from sitl.disturbances import in_file
        return in_file(load_file(path)).describe()
    described = _world_property(p, paths, plans, "disturbances", disturbance_of)
    dist_file = next((path for path, plan in zip(paths, plans) if plan.has_disturbance), None)
    sensors = args.sensors or _world_property(p, paths, plans, "sensor profiles", lambda path, plan: plan.sensors)
    out = Path(args.out or "out/fly/swarm")
    outs = [out / f"vehicle-{first + k}" for k in range(n)]
    for o in outs:
        o.mkdir(parents=True, exist_ok=True)
    names = [f"vehicle {first + k} ({plan.name or Path(path).stem})" for k, (path, plan) in enumerate(zip(paths, plans))]
    for name, plan in zip(names, plans):
        say(f"{PROG}: {name}: {describe(plan)}", args.quiet)
    truth = TruthListener(args.truth_port or 0) if args.launch or args.truth_port else None
    sitl = None
    gcss: list[Gcs] = []
    homes = None
    try:
        if args.launch:
            base = free_udp_ports(n)
            gcss = [Gcs(f"udpin:127.0.0.1:{base + k}", target=instances.system_id(k)) for k in range(n)]
            cfg = SitlConfig(speed=args.speed, airframe=args.airframe, controller=args.controller, seed=args.seed,
                             disturbance=dist_file, sensors=sensors, estimator=args.estimator,
                             failures=paths[0] if plans[0].failures else None,
                             vehicle_failures={k: paths[k] for k in range(1, n) if plans[k].failures},
                             truth_port=truth.port, gcs_port=14550, api_port=base, sim_port=free_udp_ports(n),
                             vehicles=n)
            homes = cfg.vehicle_homes()
            log = open(out / "sitl.log", "w")
            sitl = Sitl(cfg, log=log)
            sitl.start()
            why = sitl.wait_ready(60.0)
            if why:
                sys.stderr.write(f"{PROG}: error: SITL did not start: {why} (see {out / 'sitl.log'})\n")
                return 1
            say(f"launched a world of {n} vehicles at --speed {args.speed}"
                + (f" in {described}" if described else "") + f" (log: {out / 'sitl.log'}); "
                "QGroundControl on udp 14550 sees them all", args.quiet)
        else:
            gcss = [Gcs(f"udpin:127.0.0.1:{instances.api_port(first + k)}", target=instances.system_id(first + k))
                    for k in range(n)]
        for g, o in zip(gcss, outs):
            g.record(o / "flight.tlog")
        flights: dict[int, dict] = {}
        failed: dict[int, str] = {}

        def run(k):
            try:
                flights[k] = fly(gcss[k], plans[k], args.quiet, args.timeout, args.ready_timeout,
                                 prefix=f"[{names[k]}] ")
            except (FlightFailed, TimeoutError) as exc:
                failed[k] = str(exc)
        threads = [threading.Thread(target=run, args=(k,), daemon=True) for k in range(n)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        rows = [_last_rows(g, truth) for g in gcss]
        origins = _origins(gcss, homes)
    finally:
        for g in gcss:
            g.close()
        if truth is not None:
            truth.close()
        if sitl is not None:
            sitl.stop()
    summary = []
    for k in range(n):
        if k in failed:
            sys.stderr.write(f"{PROG}: {names[k]}: mission failed: {failed[k]}\n")
        m = report(outs[k], plans[k], rows[k], flights.get(k), args, prefix=f"[{names[k]}] ")
        summary.append(dict(vehicle=first + k, system_id=instances.system_id(first + k), mission=paths[k],
                            completed=k in flights and flights[k]["complete"], failure=failed.get(k),
                            origin_enu_m=list(origins[k]), metrics=f"{outs[k].name}/metrics.json"))
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    if not args.no_plots:
        fleet_plot(out / "paths.png", names, rows, origins)
    code = 1 if failed else 0
    if code == 0:
        print(f"results in {out}/: vehicle-*/ (flight.tlog, telemetry.csv, metrics.json"
              + ("" if args.no_plots else ", *.png") + "), summary.json" + ("" if args.no_plots else ", paths.png"))
    return code


if __name__ == "__main__":
    sys.exit(main())
