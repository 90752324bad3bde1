"""Issue 9, item 3: hostile data files. Every reader of data files (missions in YAML, .plan and
WPL, parameter files, airframes, gain presets, disturbances) goes through quadcommon.config's
bounded reader; each hostile file must give one line naming FILE:LINE, within a second and in
bounded memory, and the processes must exit 2 with that line. Before the fix 39 of the red
team's 161 files gave tracebacks, and a 487-byte file grew to 3.5 GB."""
import os
import re
import subprocess
import sys

import pytest

from tests.sitl_harness import ROOT

LOAD_S = 1.0                 # CPU time a refusal may take, in process (not wall time: a busy
                             # machine stretched a 0.3 s refusal to 1.5 s of wall time)
PEAK_BYTES = 64 << 20        # resident memory it may add to the interpreter's

_LAUGHS = 'a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n' + "".join(
    f"{n}: &{n} [" + ",".join([f"*{p}"] * 9) + "]\n" for p, n in zip("abcdefgh", "bcdefghi"))

YAML = {                                        # name -> (content, what the line must say)
    "laughs.yaml": (_LAUGHS, "aliases"),                                    # 487 bytes -> 3.5 GB before
    "deep-flow.yaml": ("name: x\nitems: " + "[" * 100_000 + "]" * 100_000 + "\n", "nest"),
    "deep-block.yaml": ("".join("  " * k + f"k{k}:\n" for k in range(200)) + "  " * 200 + "v: 1\n", "nested"),
    "int-1e400.yaml": ("mass_kg: 1" + "0" * 400 + "\n", "integer too large"),
    "int-5000-digits.yaml": ("mass_kg: 1" + "0" * 5000 + "\n", "integer too large"),
    "int-2e63.yaml": ("mass_kg: 9223372036854775808\n", "integer too large"),
    "tag-custom.yaml": ("name: !foo bar\n", "tags are not allowed"),
    "tag-python-name.yaml": ("name: !!python/name:os.system\n", "tags are not allowed"),
    "tag-python-apply.yaml": ('name: !!python/object/apply:os.system ["true"]\n', "tags are not allowed"),
    "tag-binary.yaml": ("name: !!binary aGVsbG8=\n", "tags are not allowed"),
    "tag-set.yaml": ("name: !!set {a, b}\n", "tags are not allowed"),
    "tag-timestamp.yaml": ("name: iris\nmass_kg: !!timestamp 2001-13-45\n", "tags are not allowed"),
    "merge.yaml": ("base: {mass_kg: 1.5}\nother:\n  <<: {mass_kg: 2}\n", "merge keys"),
    "two-documents.yaml": ("name: a\n---\nname: b\n", "one YAML document"),
    "complex-key.yaml": ("? [a, b]\n: 1\n", "plain value"),
    "nul.yaml": ("name: a\n\x00\n", "not valid YAML"),
    "flat-200k.yaml": ("".join(f"k{k}: {k}\n" for k in range(200_000)), "more than"),
    "flow-million.yaml": ("items: [" + "{}," * 1_000_000 + "]\n", "more than"),
    "too-large.yaml": ("#" + "x" * (5 << 20) + "\n", "too large"),
    "bad-date.yaml": ("name: iris\nmass_kg: 2001-02-30\n", ""),         # a date is text here: refused as such
    "duplicate.yaml": ("name: a\nname: b\n", "duplicate key"),
}
YAML_BYTES = {"not-utf8.yaml": (b"name: iris\nmass_kg: \xff\xfe\n", "not a UTF-8")}

_ITEM = '{"type":"SimpleItem","command":16,"frame":3,"params":[0,0,0,0,47.39,8.54,5],"autoContinue":true}'


def _plan(items: str) -> str:
    return '{"fileType":"Plan","version":1,"mission":{"version":2,"items":[' + items + ']}}\n'


PLAN = {
    "deep.plan": ('{"fileType": "Plan", "mission": ' + "[" * 100_000 + "]" * 100_000 + "}\n", "nest"),
    "int-5000-digits.plan": (_plan(_ITEM.replace("47.39", "1" + "0" * 5000)), "integer too large"),
    "float-1e400.plan": (_plan(_ITEM.replace("47.39", "1e400")), "finite"),
    "nan.plan": (_plan(_ITEM.replace("47.39", "NaN")), "not valid JSON"),
    "param-1e300.plan": (_plan(_ITEM.replace("[0,0,0,0,", "[0,0,1e300,0,")), "32-bit float"),   # undownloadable
    "million-items.plan": (_plan(",".join(["{}"] * 1_000_000)), "more than"),   # 2.1 GB before
    "3000-items.plan": (_plan(",".join([_ITEM] * 3000)), "at most 2000"),
    "duplicate.plan": ('{"fileType": "Plan", "fileType": "Plan"}\n', "duplicate key"),
}
PLAN_BYTES = {"not-utf8.plan": (b'{"fileType": "Plan",\n "x": "\xc3\x28"}\n', "not a UTF-8")}
WPL = {
    "70000-items.waypoints": ("QGC WPL 110\n" + "".join(f"{k}\t0\t1\t16\t0\t0\t0\t0\t0\t0\t-5\t1\n"
                                                        for k in range(70_000)), "at most 2000"),
    "million-items.waypoints": ("QGC WPL 110\n" + "0 0 1 16 0 0 0 0 0 0 -5 1\n" * 1_000_000, "too large"),
    "int-5000-digits.waypoints": ("QGC WPL 110\n1" + "0" * 5000 + " 0 1 16 0 0 0 0 0 0 -5 1\n", "integer"),
}
WPL_BYTES = {"not-utf8.waypoints": (b"QGC WPL 110\n0\t0\t1\t16\t0\t0\t0\t0\t\xff\t0\t-5\t1\n", "not a UTF-8")}
YAML_MISSIONS = {"3000-items.yaml": ("name: m\nitems:\n" + "  - {pos: [0, 0, 1]}\n" * 3000, "at most 2000")}


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("hostile")
    out = {}
    for table in (YAML, PLAN, WPL, YAML_MISSIONS):
        for name, (text, expect) in table.items():
            (folder / name).write_text(text)
            out[name] = (folder / name, expect)
    for table in (YAML_BYTES, PLAN_BYTES, WPL_BYTES):
        for name, (data, expect) in table.items():
            (folder / name).write_bytes(data)
            out[name] = (folder / name, expect)
    return out


CASES = ([(loader, name) for name in [*YAML, *YAML_BYTES]
          for loader in ("mission", "params", "airframe", "gain preset", "disturbance")]
         + [("mission", name) for name in [*PLAN, *PLAN_BYTES, *WPL, *WPL_BYTES, *YAML_MISSIONS]])

# Run in one fresh interpreter, so that its peak resident memory measures what the loads took.
_CHILD = r"""
import json, resource, signal, sys, time
from flightstack.control.gains import load_preset
from flightstack.paramfile import ParamFile
from flightstack.params import build_registry
from quadcommon.airframe import load_airframe
from quadcommon.config import ConfigError
from quadcommon.missionfile import load_mission
from sitl import disturbances
LOADERS = {
    "mission": load_mission,
    "params": lambda path: ParamFile(build_registry(load_preset("iris"), "smc-aladrc"), path),
    "airframe": lambda path: load_airframe(path),
    "gain preset": lambda path: load_preset(path),
    "disturbance": lambda path: disturbances.load(path),
}
rss = lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"baseline_kb": rss()}), flush=True)
# A regression must fail this test, not the machine: 1 GB more address space, 10 s a file.
vm_kb = int(next(l for l in open("/proc/self/status") if l.startswith("VmSize")).split()[1])
resource.setrlimit(resource.RLIMIT_AS, ((vm_kb << 10) + (1 << 30), resource.RLIM_INFINITY))
def _alarm(signum, frame):
    raise TimeoutError("still loading after 10 s")
signal.signal(signal.SIGALRM, _alarm)
for loader, path in json.loads(sys.stdin.read()):
    t0 = time.process_time()
    signal.alarm(10)
    try:
        LOADERS[loader](path)
        msg = None
    except ConfigError as exc:
        msg = str(exc)
    except BaseException as exc:
        msg = "UNEXPECTED " + type(exc).__name__ + ": " + str(exc)[:200]
    finally:
        signal.alarm(0)
    print(json.dumps({"loader": loader, "path": path, "msg": msg, "s": time.process_time() - t0,
                      "rss_kb": rss()}), flush=True)
"""


@pytest.fixture(scope="module")
def results(files):
    import json
    cases = [(loader, str(files[name][0])) for loader, name in CASES]
    r = subprocess.run([sys.executable, "-c", _CHILD], cwd=ROOT, input=json.dumps(cases), capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    lines = [json.loads(l) for l in r.stdout.splitlines()]
    baseline = lines[0]["baseline_kb"]
    return baseline, {(d["loader"], d["path"]): d for d in lines[1:]}


@pytest.mark.parametrize("loader,name", CASES)
def test_a_hostile_file_is_refused_with_its_line_quickly_and_in_bounded_memory(files, results, loader, name):
    path, expect = files[name]
    baseline_kb, by_case = results
    r = by_case[(loader, str(path))]
    msg = r["msg"]
    assert msg is not None, "loaded without complaint"
    assert re.match(rf"^{re.escape(str(path))}:\d+: \S", msg), msg
    assert "\n" not in msg and len(msg) < 300, msg
    assert expect in msg, msg
    assert r["s"] < LOAD_S, (r["s"], msg)                  # measured: 0.33 s at most
    assert (r["rss_kb"] - baseline_kb) * 1024 < PEAK_BYTES, (r["rss_kb"] - baseline_kb, msg)


# -- the processes: exit 2, one line, FILE:LINE --------------------------------------------------
PROCESS_CASES = [
    (["-m", "flightstack", "--autostart"], "laughs.yaml"),
    (["-m", "flightstack", "--autostart"], "million-items.plan"),
    (["-m", "flightstack", "--autostart"], "deep.plan"),
    (["-m", "flightstack", "--autostart"], "70000-items.waypoints"),   # MISSION_CURRENT overflowed
    (["-m", "flightstack", "--autostart"], "3000-items.yaml"),
    (["-m", "flightstack", "--params"], "int-1e400.yaml"),
    (["-m", "flightstack", "--params"], "not-utf8.yaml"),
    (["-m", "flightstack", "--airframe"], "tag-python-name.yaml"),
    (["-m", "sitl", "--port", "0", "--disturbance"], "laughs.yaml"),
    (["-m", "sitl", "--port", "0", "--airframe"], "deep-flow.yaml"),
    (["-m", "groundstation.fly"], "merge.yaml"),
]


# Each process runs under this preamble, which writes its own peak resident memory (VmHWM) to
# a file at exit. Not getrusage: on Linux a child's ru_maxrss starts from its parent's resident
# size at the fork (kept across exec), so under a large pytest process it measures pytest.
_PEAK = r"""
import atexit, os, runpy, sys
def _peak():
    with open("/proc/self/status") as f:
        kb = next(line.split()[1] for line in f if line.startswith("VmHWM:"))
    with open(os.environ["PEAK_FILE"], "w") as f:
        f.write(kb)
atexit.register(_peak)
runpy.run_module(sys.argv.pop(1), run_name="__main__", alter_sys=True)
"""


def test_the_processes_exit_2_with_one_line_naming_file_and_line(files, tmp_path):
    procs = []
    for k, (args, name) in enumerate(PROCESS_CASES):
        path, peak = files[name][0], tmp_path / f"peak-{k}"
        assert args[0] == "-m"
        procs.append((name, path, peak, subprocess.Popen(
            [sys.executable, "-c", _PEAK, *args[1:], str(path)], cwd=ROOT, stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE, text=True, env={**os.environ, "PEAK_FILE": str(peak)})))
    try:
        for name, path, peak, p in procs:
            _, err = p.communicate(timeout=60)
            assert p.returncode == 2, (name, p.returncode, err)
            lines = [l for l in err.splitlines() if l.strip()]
            assert len(lines) == 1 and "Traceback" not in err, (name, err)
            assert f"{path}:" in lines[0] and re.search(rf"{re.escape(str(path))}:\d+: ", lines[0]), (name, lines)
            # each would have grown to gigabytes before the fix (a refusal takes 30 to 45 MB)
            assert int(peak.read_text()) < 150_000, (name, peak.read_text())   # kB
    finally:
        for _, _, _, p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
