"""`--sitl`: one sweep run flown through the real SITL pair over MAVLink, the way `scripts/fly
--launch` flies a mission: the plant and the flight controller on free ports at --speed max,
the mission uploaded and flown by groundstation.fly, both processes always stopped.

What maps onto the pair (everything else is refused when the spec is read):
- airframe scale axes: a perturbed airframe file for the plant; the flight controller keeps the
  nominal airframe (or the same file with `controller_model: true`);
- wind_scale: a disturbance file with the eq. 38 wind at that scale (it replaces the mission's
  own eq. 38 entry and keeps its other ones, such as the step);
- noise_pos_m / noise_att_rad (and sensor profiles without delay): the flight controller's
  --truth-noise-pos / --truth-noise-att;
- gain overrides: a --gains file; gain_scale: the MC_POS_GSCALE parameter; seed: --seed.
Metrics: rmse_m and max_err_m, 3-D, over groundstation.fly's tracking window (from 3 s after
the first timed item).
"""
from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path

import yaml

from closedloop.cases import CASES
from closedloop.sweep import axes as ax
from closedloop.sweep.worker import SITL_METRICS
from quadcommon.config import ConfigError

SITL_AXES = tuple(ax.AIRFRAME_SCALES) + ("wind_scale", "noise_pos_m", "noise_att_rad", "sensors",
                                         "estimator", "failures", "seed")
SITL_KEYWORDS = {"noise_pos_m": "--truth-noise-pos", "noise_att_rad": "--truth-noise-att"}
FLY_TIMEOUT_S = 900.0


def mission_for(case_name: str) -> Path | None:
    """The built-in mission file of a paper case (missions/NAME.yaml), if there is one."""
    from quadcommon.missionfile import find_mission
    if case_name not in CASES:
        return None
    try:
        return find_mission(f"{case_name}.yaml")
    except ConfigError:
        return None


def check_spec(spec) -> None:
    for c in spec.cases:
        if c.mission is None and mission_for(c.name) is None:
            raise spec.error("cases", f"{c.name} has no mission file in missions/: with --sitl name "
                             "mission files (or spiral, spiral-wind, step, hover)")
    for a in spec.axes:
        if not (a.name in SITL_AXES or ax.is_gain_axis(a.name)):
            raise spec.error("axes", f"{a.name} cannot be flown through the SITL pair (it can: "
                             f"{', '.join(SITL_AXES)}, gains.<path>)")
        if a.name in ax.NAMED:
            for v in a.values:
                bad = [k for k, val in ax.NAMED[a.name][v].items()
                       if k not in SITL_KEYWORDS and not (k == "meas_delay_s" and val == 0)]
                if bad:
                    raise spec.error("axes", f"{a.name} {v!r} sets {', '.join(bad)}, which the SITL pair "
                                     "does not take")
    bad = [m for m in spec.metrics if m not in SITL_METRICS]
    if bad:
        raise spec.error("metrics", f"{', '.join(bad)} are in-process metrics; with --sitl: "
                         f"{', '.join(SITL_METRICS)}")
    if spec.duration_s is not None:
        raise spec.error("duration_s", "a mission sets its own duration: leave duration_s out with --sitl")


def airframe_yaml(af) -> str:
    d = dict(name=af.name, mass_kg=af.mass_kg, gravity_m_s2=af.gravity_m_s2,
             inertia_kg_m2=list(af.inertia_kg_m2), drag_trans_n_s_m=af.drag_trans_n_s_m,
             drag_rot_n_m_s_rad=af.drag_rot_n_m_s_rad, yaw_moment_m=af.yaw_moment_m,
             thrust_max_n=af.thrust_max_n, motor_tau_up_s=af.motor_tau_up_s,
             motor_tau_down_s=af.motor_tau_down_s,
             rotors=[dict(name=r.name, x_m=r.x_m, y_m=r.y_m, yaw_sign=r.yaw_sign) for r in af.rotors])
    return yaml.safe_dump(d, sort_keys=False)


def disturbance_yaml(mission: Path, wind_scale: float) -> str:
    raw = yaml.safe_load(mission.read_text()) if mission.suffix in (".yaml", ".yml") else {}
    own = (raw or {}).get("disturbance") or []
    if isinstance(own, str):
        own = [{"type": own}]
    elif isinstance(own, dict):
        own = [own]
    parts = [d for d in own if d.get("type") not in ("eq38", "eq38-noyaw", "none")]
    if wind_scale > 0.0:
        parts.append({"type": "eq38", "scale": wind_scale})
    return yaml.safe_dump({"disturbance": parts or "none"})


def fly_one(params: dict) -> tuple[str, str, dict]:
    from groundstation.client import Gcs
    from groundstation.flightlog import samples
    from groundstation.flightmetrics import metrics
    from groundstation.fly import FlightFailed, fly
    from groundstation.launcher import Sitl, SitlConfig, free_udp_port
    from quadcommon.missionfile import load_mission
    from closedloop.sweep.gainset import merged
    from closedloop.sweep.worker import _nominal
    mission = Path(params["mission_path"])
    plan = load_mission(mission)
    values = params["axes"]
    with tempfile.TemporaryDirectory(prefix="sweep-sitl-") as tmp:
        tmp = Path(tmp)
        nominal = _nominal(params["airframe"])
        plant_af = ax.perturb(nominal, values)
        plant_args, fc_args = [], []
        fc_airframe = params["airframe"]
        if plant_af is not nominal:
            (tmp / "airframe.yaml").write_text(airframe_yaml(plant_af))
            plant_args += ["--airframe", str(tmp / "airframe.yaml")]
            if params["controller_model"] == "true":
                fc_airframe = str(tmp / "airframe.yaml")
        disturbance = str(mission) if plan.has_disturbance else None
        if "wind_scale" in values:
            (tmp / "disturbance.yaml").write_text(disturbance_yaml(mission, float(values["wind_scale"])))
            disturbance = str(tmp / "disturbance.yaml")
        for keyword, value in ax.run_keywords(values).items():
            if keyword in SITL_KEYWORDS:
                fc_args += [SITL_KEYWORDS[keyword], repr(float(value))]
            elif value:
                raise ConfigError(f"{keyword} cannot be flown through the SITL pair")
        if params["preset"] or params["gains"]:
            data = merged(params["preset"] or nominal.name, [tuple(g) for g in params["gains"]])
            (tmp / "gains.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
            fc_args += ["--gains", str(tmp / "gains.yaml")]
        if params["gain_scale"] != 1.0:
            plan = dataclasses.replace(plan, params={**plan.params, "MC_POS_GSCALE": params["gain_scale"]})
        gcs = Gcs("udpin:127.0.0.1:0")
        cfg = SitlConfig(speed="max", airframe=fc_airframe, controller=params["cascade"], seed=params["seed"],
                         disturbance=disturbance, gcs_port=free_udp_port(),
                         api_port=gcs.conn.port.getsockname()[1], sim_port=free_udp_port(),
                         rate_hz=params["rate_hz"], physics_hz=params["physics_hz"],
                         plant_args=plant_args, fc_args=fc_args)
        log = open(tmp / "sitl.log", "w")
        sitl = Sitl(cfg, log=log)
        try:
            sitl.start()
            why = sitl.wait_ready(60.0)
            if why:
                log.flush()
                tail = (tmp / "sitl.log").read_text().strip().splitlines()[-1:]
                raise RuntimeError(f"SITL did not start: {why}" + (f" ({tail[0]})" if tail else ""))
            try:
                flight = fly(gcs, plan, True, FLY_TIMEOUT_S)
            except (FlightFailed, TimeoutError) as exc:
                return "diverged", f"mission failed: {exc}", {}
            rows = samples(gcs)
            m = metrics(plan, flight, rows, 3.0)
        finally:
            gcs.close()
            sitl.stop()
            log.close()
    if "rmse_m" not in m:
        return "diverged", "no tracking samples in the mission's window", {}
    return "ok", "", dict(rmse_m=round(m["rmse_m"]["norm"], 9), max_err_m=round(m["max_err_m"]["norm"], 9))
