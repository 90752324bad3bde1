"""Sweep specs: read and check a spec file, and resolve it into the list of runs it means.

A spec (YAML; docs/sweeps.md has the full format):

    name: robustness
    cases: [spiral-wind]                  # paper cases, or mission files (with --sitl)
    controllers:
      - smc-aladrc
      - {name: ladrc-x1.3, cascade: ladrc, gain_scale: 1.3}
    draws: 200                            # random draws of the random axes
    seed: 1
    axes:
      mass_scale: {uniform: [0.8, 1.2]}
      motor_tau_scale: {log-uniform: [0.5, 2.0]}
      sensors: mocap                      # a constant
      noise_pos_m: {grid: [0, 0.002]}     # a grid: every value with every draw
    exclude:                              # grid points not to fly (all listed values must match)
      - {sensors: [px4-gz], noise_pos_m: [0.002]}
    metrics: [rmse_m, rmse5_m]

Resolution is deterministic and independent of execution order: draw i of axis A takes its value
from a generator seeded by (spec seed, A, i), and run seeds from (spec seed, i), so every
controller flies the same draws (the paired design) and growing `draws` keeps the earlier runs.
Each run is identified by the SHA-256 of its resolved parameters (its content key).
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import random
from dataclasses import dataclass, field
from pathlib import Path

from quadcommon.config import ConfigError, Section, load_file
from closedloop.cases import CASES
from closedloop.sweep import axes as ax
from closedloop.sweep.gainset import build
from closedloop.sweep.worker import METRICS, TWIN_METRICS

SCHEMA = 1                # part of every key: bump when a run's meaning changes
KEYS = ("name", "description", "cases", "controllers", "axes", "draws", "seed", "paired", "airframe",
        "controller_model", "rate_hz", "physics_hz", "duration_s", "metrics", "primary", "compare",
        "group_by", "exclude")
DISTRIBUTIONS = ("uniform", "log-uniform", "normal")
AXIS_KEYS = ("grid",) + DISTRIBUTIONS + ("clip",)
MISSION_SUFFIXES = (".yaml", ".yml", ".plan", ".waypoints")
DEFAULT_METRICS = ("rmse_m", "rmse5_m", "max_err_m", "sat_fraction")
RUNNERS = ("in-process", "sitl")
NOT_KEYED = ("mission_path",)
WINDOW_FROM_S = {"rmse_m": 2.0, "rmse_x_m": 2.0, "rmse_y_m": 2.0, "rmse_z_m": 2.0, "max_err_m": 2.0,
                 "rmse5_m": 5.0}     # run parameters that say where, not what
MAX_RUNS = 10_000_000


@dataclass(frozen=True)
class Controller:
    label: str
    cascade: str
    gain_scale: float = 1.0
    preset: str | None = None                       # None: the controller airframe's preset
    gains: tuple[tuple[str, object], ...] = ()      # (path, value) overrides of the preset


@dataclass(frozen=True)
class Axis:
    name: str
    kind: str                  # const, grid, uniform, log-uniform, normal
    values: tuple = ()         # const: (v,); grid: the values
    params: tuple = ()         # uniform / log-uniform: (lo, hi); normal: (mean, std)
    clip: tuple | None = None

    @property
    def random(self) -> bool:
        return self.kind in DISTRIBUTIONS

    def draw(self, rng: random.Random) -> float:
        if self.kind == "uniform":
            lo, hi = self.params
            return lo + (hi - lo) * rng.random()
        if self.kind == "log-uniform":
            lo, hi = self.params
            return math.exp(math.log(lo) + (math.log(hi) - math.log(lo)) * rng.random())
        mean, std = self.params
        v = rng.gauss(mean, std)
        if self.clip is not None:
            v = min(max(v, self.clip[0]), self.clip[1])
        return v


@dataclass(frozen=True)
class Case:
    name: str                  # a paper case name, or the mission file as written in the spec
    mission: Path | None = None
    mission_sha: str | None = None


@dataclass(frozen=True)
class Run:
    key: str                   # content key: SHA-256 of params (hex, 16 characters)
    pair: str                  # the draw this run belongs to: the same for every controller
    params: dict


@dataclass
class Spec:
    name: str
    source: str
    text_sha: str
    cases: tuple[Case, ...]
    controllers: tuple[Controller, ...]
    axes: tuple[Axis, ...]
    draws: int = 1
    seed: int = 0
    paired: bool = True
    airframe: str = "iris"
    controller_model: str = "nominal"
    rate_hz: float = 500.0
    physics_hz: float = 1000.0
    duration_s: float | None = None
    metrics: tuple[str, ...] = DEFAULT_METRICS
    primary: str = "rmse_m"
    compare: tuple[tuple[str, str], ...] = ()
    group_by: tuple[str, ...] = ()
    exclude: tuple[tuple[tuple[str, tuple], ...], ...] = ()   # ((axis, values), ...) per entry
    description: str = ""
    lines: dict = field(default_factory=dict)      # field -> line, for errors found later

    @property
    def grid_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if a.kind == "grid")

    @property
    def random_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if a.random)

    def excluded(self, grid: dict) -> bool:
        """Whether a grid point is one the spec's `exclude` entries leave out."""
        return any(all(grid.get(name) in vals for name, vals in entry) for entry in self.exclude)

    def points(self) -> list[dict]:
        """The grid points flown (every grid value combined, less the excluded ones)."""
        grids = [[(a.name, v) for v in a.values] for a in self.grid_axes]
        return [dict(p) for p in itertools.product(*grids) if not self.excluded(dict(p))]

    def error(self, key: str, problem: str) -> ConfigError:
        return ConfigError(f"{self.source}:{self.lines.get(key, 1)}: {key}: {problem}")

    def check_runner(self, runner: str) -> None:
        """Raise ConfigError for what this spec asks that `runner` cannot fly."""
        if runner == "in-process":
            for c in self.cases:
                if c.mission is not None:
                    raise self.error("cases", f"{c.name} is a mission file: mission files fly only through "
                                     "the SITL pair (run with --sitl); in process use a paper case "
                                     f"({', '.join(CASES)})")
            return
        from closedloop.sweep.sitlrun import check_spec
        check_spec(self)

    def runs(self, runner: str = "in-process") -> list[Run]:
        """Every run of the spec, in a fixed order: case, grid point, draw, controller."""
        if runner not in RUNNERS:
            raise ValueError(f"unknown runner {runner!r}")
        self.check_runner(runner)
        consts = {a.name: a.values[0] for a in self.axes if a.kind == "const"}
        out = []
        calm_twin = any(m in TWIN_METRICS for m in self.metrics)
        for case in self.cases:
            mission = case.mission
            if runner == "sitl" and mission is None:
                from closedloop.sweep.sitlrun import mission_for
                mission = mission_for(case.name)
                case = Case(case.name, None, hashlib.sha256(mission.read_bytes()).hexdigest()[:16])
            for grid in self.points():
                for draw in range(self.draws):
                    for ctl in self.controllers:
                        salt = () if self.paired else (ctl.label,)
                        values = dict(consts)
                        values.update(grid)
                        for a in self.random_axes:
                            values[a.name] = a.draw(random.Random(derive(self.seed, "axis", a.name, draw, *salt)))
                        gain_axes = sorted((k[len("gains."):], v) for k, v in values.items() if ax.is_gain_axis(k))
                        run_values = {k: v for k, v in sorted(values.items())
                                      if not ax.is_gain_axis(k) and k != "seed"}
                        seed = values.get("seed", derive(self.seed, "run", draw, *salt))
                        params = dict(
                            v=SCHEMA, runner=runner, case=case.name, mission_sha=case.mission_sha,
                            controller=ctl.label, cascade=ctl.cascade, gain_scale=ctl.gain_scale,
                            preset=ctl.preset, gains=[list(g) for g in sorted(dict(list(ctl.gains) + gain_axes).items())],
                            airframe=self.airframe, controller_model=self.controller_model,
                            rate_hz=self.rate_hz, physics_hz=self.physics_hz,
                            duration_s=self.duration_s if self.duration_s is not None
                            else (CASES[case.name].duration_s if case.name in CASES else None),
                            axes=run_values, seed=seed, draw=draw, calm_twin=calm_twin)
                        if runner == "sitl":
                            params["mission_path"] = str(mission)     # where, not what: not in the key
                        point_id = dict(case=case.name, mission_sha=case.mission_sha, runner=runner,
                                        grid=sorted(grid.items()), draw=draw, salt=list(salt))
                        keyed = {k: v for k, v in params.items() if k not in NOT_KEYED}
                        out.append(Run(content_key(keyed), content_key(point_id), params))
        return out

    def group_of(self, params: dict) -> dict:
        """The summary group a run belongs to: its values of the group_by fields."""
        out = {}
        for g in self.group_by:
            if g == "case":
                out["case"] = params["case"]
            elif ax.is_gain_axis(g):
                out[g] = dict(params["gains"]).get(g[len("gains."):])
            elif g == "seed":
                out[g] = params["seed"]
            else:
                out[g] = params["axes"].get(g)
        return out


def derive(*parts) -> int:
    """A 31-bit seed from the parts: stable across runs, machines and Python versions."""
    h = hashlib.sha256(json.dumps(parts, separators=(",", ":")).encode()).digest()
    return int.from_bytes(h[:4], "big") & 0x7FFFFFFF


def content_key(obj) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# -- reading --------------------------------------------------------------------------------
def load_spec(path: str | Path) -> Spec:
    """Read and check a spec file; ConfigError names the file, line and field of any problem."""
    root = load_file(path)
    text_sha = hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]
    return parse_spec(root, Path(path), text_sha)


def parse_spec(s: Section, path: Path, text_sha: str = "") -> Spec:
    s.allow_only(*KEYS)
    from quadcommon.airframe import load_airframe
    airframe = s.string("airframe", "iris")
    try:
        nominal = load_airframe(airframe)
    except ConfigError as exc:
        raise s.error("airframe", str(exc)) from None
    controllers = _controllers(s, nominal.name)
    spec = Spec(name=s.string("name", path.stem), source=s.source, text_sha=text_sha,
                cases=_cases(s, path), controllers=controllers, axes=(), airframe=airframe,
                lines={k: s.line_of(k) for k in s.keys()}, description=s.string("description", ""))
    spec.draws = s.integer("draws", 1, lo=1, hi=1_000_000)
    spec.seed = s.integer("seed", 0, lo=0, hi=2 ** 31 - 1)
    spec.paired = s.boolean("paired", True)
    spec.controller_model = s.string("controller_model", "nominal", choices=("nominal", "true"))
    spec.rate_hz = s.number("rate_hz", 500.0, lo=0.0, lo_open=True, hi=10000.0)
    spec.physics_hz = s.number("physics_hz", 1000.0, lo=0.0, lo_open=True, hi=100000.0)
    ratio = spec.physics_hz / spec.rate_hz
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise s.error("physics_hz", f"must be a whole multiple of rate_hz ({spec.rate_hz:g}), "
                      f"got {spec.physics_hz:g}")
    spec.duration_s = s.number("duration_s", lo=0.0, lo_open=True, hi=3600.0) if s.has("duration_s") else None
    spec.axes = _axes(s, [(c.preset or nominal.name, c.gains) for c in controllers])
    if spec.random_axes and not s.has("draws"):
        raise s.error("axes", f"random axes ({', '.join(a.name for a in spec.random_axes)}) need "
                      "`draws: N` at the top level")
    spec.metrics = _names(s, "metrics", METRICS, DEFAULT_METRICS, "metric")
    spec.primary = s.string("primary", spec.metrics[0], choices=spec.metrics)
    for m, t_from in WINDOW_FROM_S.items():
        short = [c.name for c in spec.cases if c.name in CASES
                 and (spec.duration_s or CASES[c.name].duration_s) <= t_from]
        if m in spec.metrics and short:
            raise s.error("metrics", f"{m} needs flights longer than {t_from:g} s; {short[0]} flies "
                          f"{spec.duration_s or CASES[short[0]].duration_s:g} s (see duration_s)")
    spec.compare = _compare(s, spec)
    spec.group_by = _group_by(s, spec)
    spec.exclude = _exclude(s, spec)
    _check_points(s, spec)
    s.reject_unknown()
    n = len(spec.cases) * spec.draws * len(spec.controllers) * math.prod(len(a.values) for a in spec.grid_axes)
    if n > MAX_RUNS:
        raise s.error("draws", f"the spec means {n} runs, more than the {MAX_RUNS} a sweep allows")
    return spec


def _cases(s: Section, path: Path) -> tuple[Case, ...]:
    out = []
    for i, (v, line) in enumerate(s.items("cases")):
        where = f"{s.source}:{line}: cases[{i}]"
        if not isinstance(v, str):
            raise ConfigError(f"{where}: must be a case name or a mission file, got {v!r}")
        if v in CASES:
            out.append(Case(v))
            continue
        if not v.endswith(MISSION_SUFFIXES):
            raise ConfigError(f"{where}: unknown case {v!r}; expected one of {', '.join(CASES)} or a "
                              "mission file (.yaml, .plan, .waypoints)")
        p = Path(v)
        cands = [(path.parent / p) if not p.is_absolute() else p, p]
        if len(p.parts) == 1:                  # a built-in mission by name: square.plan
            from quadcommon.missionfile import find_mission
            try:
                cands.append(find_mission(v))
            except ConfigError:
                pass
        for cand in cands:
            if cand.is_file():
                out.append(Case(v, cand, hashlib.sha256(cand.read_bytes()).hexdigest()[:16]))
                break
        else:
            raise ConfigError(f"{where}: mission file {v} not found (relative to the spec or the "
                              "working directory, nor a built-in mission)")
    if not out:
        raise s.error("cases", "must name at least one case")
    if len({c.name for c in out}) != len(out):
        raise s.error("cases", "names a case twice")
    return tuple(out)


def _controllers(s: Section, default_preset: str) -> tuple[Controller, ...]:
    from flightstack.control.cascade import CASCADES
    out = []
    for i, (v, line) in enumerate(s.items("controllers")):
        where = f"{s.source}:{line}: controllers[{i}]"
        if isinstance(v, str):
            if v not in CASCADES:
                raise ConfigError(f"{where}: unknown controller {v!r}; expected one of {', '.join(CASCADES)} "
                                  "or a mapping {name, cascade, gain_scale, preset, gains}")
            out.append(Controller(v, v))
            continue
        if not isinstance(v, Section):
            raise ConfigError(f"{where}: must be a controller name or a mapping, got {v!r}")
        v.allow_only("name", "cascade", "gain_scale", "preset", "gains")
        name = v.string("name") if v.has("name") else None
        if v.has("cascade"):
            cascade = v.string("cascade", choices=CASCADES)
        elif name in CASCADES:
            cascade = name
        else:
            raise v.error("cascade", f"missing: give the cascade, one of {', '.join(CASCADES)}")
        gains = ()
        if v.has("gains"):
            raw = v.raw("gains")
            if not isinstance(raw, dict):
                raise v.error("gains", "must be a mapping of preset fields, e.g. {channels: {x: {wc: 2}}}")
            gains = tuple(sorted(_flatten(raw, "")))
        preset = v.string("preset") if v.has("preset") else None
        try:
            build(preset or default_preset, gains)
        except ConfigError as exc:
            key = "preset" if not gains or "preset" in str(exc) else "gains"
            raise v.error(key, str(exc)) from None
        c = Controller(label=name or cascade, cascade=cascade, preset=preset, gains=gains,
                       gain_scale=v.number("gain_scale", 1.0, lo=0.0, lo_open=True, hi=10.0))
        v.reject_unknown()
        out.append(c)
    if not out:
        raise s.error("controllers", "must name at least one controller")
    labels = [c.label for c in out]
    dup = sorted({x for x in labels if labels.count(x) > 1})
    if dup:
        raise s.error("controllers", f"two controllers are called {dup[0]!r}: give each a distinct name")
    return tuple(out)


def _flatten(d: dict, prefix: str):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _flatten(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


def _axes(s: Section, presets: list) -> tuple[Axis, ...]:
    if not s.has("axes"):
        return ()
    a = s.section("axes")
    out = []
    for name in a.keys():
        if not (name in ax.ALL or ax.is_gain_axis(name)):
            import difflib
            near = difflib.get_close_matches(name, ax.ALL, n=1)
            raise a.error(name, "unknown axis" + (f" (did you mean {near[0]}?)" if near
                                                  else f"; expected one of {ax.known_axes_text()}"))
        raw = a.raw(name)
        out.append(_axis(a, name, raw, presets))
    return tuple(out)


def _check_value(a: Section, name: str, v, what: str, presets: list):
    """One value of axis `name` (a constant, a grid entry, a range end)."""
    if name in ax.NAMED:
        table = ax.NAMED[name]
        label = ax.NAMED_LABEL[name]
        if not isinstance(v, str) or v not in table:
            raise a.error(name, f"{what}unknown {label} {v!r}; expected one of {', '.join(table)}")
        return v
    if ax.is_gain_axis(name):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise a.error(name, f"{what}must be a finite number, got {v!r}")
        path = name[len("gains."):]
        for preset, gains in presets:   # every controller's preset must take the value
            try:
                build(preset, tuple(dict(gains, **{path: float(v)}).items()))
            except ConfigError as exc:
                raise a.error(name, f"{what}{exc}") from None
        return float(v)
    problem = ax.NUMERIC[name].check(v)
    if problem:
        raise a.error(name, what + problem)
    return v if ax.NUMERIC[name].integer else float(v)


def _axis(a: Section, name: str, raw, presets: list) -> Axis:
    if not isinstance(raw, dict):
        if isinstance(raw, list):
            raise a.error(name, "a list is ambiguous: write {grid: [...]} for a grid")
        return Axis(name, "const", (_check_value(a, name, raw, "", presets),))
    sub = a.section(name)
    sub.allow_only(*AXIS_KEYS)
    kinds = [k for k in ("grid",) + DISTRIBUTIONS if sub.has(k)]
    if len(kinds) != 1:
        raise a.error(name, "give exactly one of grid, uniform, log-uniform, normal"
                      + (f" (got {', '.join(kinds)})" if kinds else ""))
    kind = kinds[0]
    if kind == "grid":
        vals = sub.raw("grid")
        if not isinstance(vals, list) or not vals:
            raise sub.error("grid", "must be a non-empty list of values")
        checked = tuple(_check_value(a, name, v, "grid: ", presets) for v in vals)
        if len(set(checked)) != len(checked):
            raise sub.error("grid", "lists a value twice")
        if sub.has("clip"):
            raise sub.error("clip", "only a normal distribution takes clip")
        return Axis(name, "grid", checked)
    if name in ax.NAMED or (name in ax.NUMERIC and ax.NUMERIC[name].integer):
        raise sub.error(kind, f"{name} takes a constant or a grid, not a {kind} distribution")
    pair = sub.raw(kind)
    if (not isinstance(pair, list) or len(pair) != 2
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in pair)):
        what = "[mean, std]" if kind == "normal" else "[low, high]"
        raise sub.error(kind, f"must be {what}, got {pair!r}")
    p, q = float(pair[0]), float(pair[1])
    if not (math.isfinite(p) and math.isfinite(q)):
        raise sub.error(kind, f"must be finite numbers, got {pair!r}")
    clip = None
    if kind == "normal":
        if q <= 0.0:
            raise sub.error(kind, f"the standard deviation must be > 0, got {q:g}")
        _check_value(a, name, p, "normal mean: ", presets)
        if sub.has("clip"):
            c = sub.vector("clip", 2)
            if c[0] >= c[1]:
                raise sub.error("clip", f"impossible range [{c[0]:g}, {c[1]:g}]: low must be < high")
            for v in c:
                _check_value(a, name, v, "clip: ", presets)
            clip = c
        elif ax.is_gain_axis(name) or _leaves_range(name, p - 6 * q) or _leaves_range(name, p + 6 * q):
            raise sub.error(kind, f"normal({p:g}, {q:g}) can leave {name}'s legal range: add clip: [low, high]")
    else:
        if sub.has("clip"):
            raise sub.error("clip", "only a normal distribution takes clip")
        if p >= q:
            raise sub.error(kind, f"impossible range [{p:g}, {q:g}]: low must be < high")
        if kind == "log-uniform" and p <= 0.0:
            raise sub.error(kind, f"a log-uniform range must be > 0, got [{p:g}, {q:g}]")
        _check_value(a, name, p, f"{kind} low: ", presets)
        _check_value(a, name, q, f"{kind} high: ", presets)
    sub.reject_unknown()
    return Axis(name, kind, (), (p, q), clip)


def _exclude(s: Section, spec: Spec) -> tuple:
    """`exclude: [{axis: value or [values], ...}, ...]`: grid points not to fly. An entry drops
    every point whose values of all the axes it names are among the listed ones."""
    if not s.has("exclude"):
        return ()
    grid = {a.name: a for a in spec.grid_axes}
    out = []
    for i, (v, line) in enumerate(s.items("exclude")):
        where = f"{s.source}:{line}: exclude[{i}]"
        if not isinstance(v, Section) or not v.keys():
            raise ConfigError(f"{where}: must be a mapping of grid axes to values, e.g. "
                              "{sensors: px4-gz, noise_pos_m: [0.002, 0.005]}")
        entry = []
        for name in v.keys():
            if name not in grid:
                raise v.error(name, f"not a grid axis of this spec (grid axes: "
                              f"{', '.join(grid) or 'none'})")
            raw = v.raw(name)
            vals = raw if isinstance(raw, list) else [raw]
            if not vals:
                raise v.error(name, "must be a value or a non-empty list of values")
            ok = []
            for x in vals:
                x = _check_value(v, name, x, "", []) if not ax.is_gain_axis(name) else x
                if x not in grid[name].values:
                    raise v.error(name, f"{x!r} is not one of the grid's values "
                                  f"({', '.join(str(g) for g in grid[name].values)})")
                ok.append(x)
            entry.append((name, tuple(ok)))
        out.append(tuple(entry))
    return tuple(out)


def _check_points(s: Section, spec: Spec) -> None:
    """Refuse, naming the axis, a combination of axis values that cannot be flown as written
    (white noise on the EKF, a sensor failure without sensors, a failure after the flight ...)."""
    if not s.has("axes"):
        return
    a = s.section("axes")
    consts = {x.name: x.values[0] for x in spec.axes if x.kind == "const"}
    drawn = {x.name: math.nan for x in spec.random_axes}        # drawn later: taken as non-zero
    durations = {spec.duration_s or CASES[c.name].duration_s for c in spec.cases if c.name in CASES}
    points = spec.points()
    if not points:
        raise s.error("exclude", "leaves no grid point to fly")
    for grid in points:
        values = {**consts, **drawn, **grid}
        for dur in sorted(durations) or [None]:
            bad = ax.conflict(values, dur)
            if bad:
                axis, problem = bad
                at = (" (at " + ", ".join(f"{k}={v}" for k, v in grid.items()) + ")") if grid else ""
                raise a.error(axis, problem + at)


def _leaves_range(name: str, v: float) -> bool:
    return name in ax.NUMERIC and ax.NUMERIC[name].check(v) is not None


def _names(s: Section, key: str, known: dict, default: tuple, what: str) -> tuple[str, ...]:
    if not s.has(key):
        return default
    vals = s.raw(key)
    if not isinstance(vals, list) or not vals:
        raise s.error(key, f"must be a non-empty list of {what} names")
    for v in vals:
        if v not in known:
            raise s.error(key, f"unknown {what} {v!r}; expected one of {', '.join(known)}")
    if len(set(vals)) != len(vals):
        raise s.error(key, f"lists a {what} twice")
    return tuple(vals)


def _compare(s: Section, spec: Spec) -> tuple[tuple[str, str], ...]:
    labels = [c.label for c in spec.controllers]
    if not s.has("compare"):
        return tuple((labels[0], b) for b in labels[1:])
    vals = s.raw("compare")
    if not isinstance(vals, list):
        raise s.error("compare", "must be a list of [A, B] controller pairs")
    out = []
    for v in vals:
        if not (isinstance(v, list) and len(v) == 2 and all(isinstance(x, str) for x in v)):
            raise s.error("compare", f"each entry must be [A, B] (two controller names), got {v!r}")
        for x in v:
            if x not in labels:
                raise s.error("compare", f"unknown controller {x!r}; expected one of {', '.join(labels)}")
        if v[0] == v[1]:
            raise s.error("compare", f"compares {v[0]} with itself")
        out.append((v[0], v[1]))
    if out and not spec.paired:
        raise s.error("compare", "paired comparisons need the paired design (paired: true)")
    return tuple(out)


def _group_by(s: Section, spec: Spec) -> tuple[str, ...]:
    swept = [a.name for a in spec.grid_axes if a.name != "seed"]
    if not s.has("group_by"):
        return ("case",) + tuple(swept)
    vals = s.raw("group_by")
    known = ["case"] + [a.name for a in spec.axes]
    if not isinstance(vals, list):
        raise s.error("group_by", "must be a list of axis names (or case)")
    for v in vals:
        if v not in known:
            raise s.error("group_by", f"unknown field {v!r}; expected one of {', '.join(known)}")
        if v != "case" and next(a for a in spec.axes if a.name == v).random:
            raise s.error("group_by", f"{v} is drawn at random: group by a constant or a grid axis")
    return tuple(vals)
