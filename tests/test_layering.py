"""Layers point one way (STYLE.md principle 7): flightstack never imports sitl and sitl never
imports flightstack; only the MAVLink edge imports pymavlink; and every module that is not a
process edge is pure: no pymavlink, no sockets, no clock. The edges are listed here by name, so
a new module is pure unless someone says otherwise."""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TRANSPORT = {"pymavlink", "socket", "select", "selectors", "asyncio", "time", "subprocess", "signal"}

# The process edges: the only modules of the vehicle and plant packages that may do I/O or
# read the wall clock, each for the reason given.
EDGES = {
    "flightstack/__main__.py": "command line",
    "flightstack/app.py": "the process: select loop, signals, wall-clock link timers",
    "flightstack/simport.py": "the sim link's socket and its loss timer",
    "flightstack/paramfile.py": "the parameter file",
    "flightstack/flightlog.py": "the onboard flight logs' folder and files",
    "flightstack/mavlink/": "the MAVLink edge: links, codec, GCS protocol",
    "sitl/__main__.py": "command line",
    "sitl/app.py": "the plant process: socket, signals, link timers",
    "sitl/pacing.py": "wall-clock pacing (clock and select injectable)",
    "sitl/simlink.py": "the sim link's codec",
    "quadcommon/cli.py": "command-line helpers",
    "quadcommon/fastmav.py": "the sim link's fast MAVLink path, derived from pymavlink's definitions",
}
# Of those, the ones that may import pymavlink (the MAVLink edge).
PYMAVLINK = ("flightstack/mavlink/", "sitl/simlink.py", "quadcommon/fastmav.py",
             "closedloop/bench_codec.py")      # the benchmark times pymavlink against the fast path


def imports_of(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module.split(".")[0])
    return out


def files(pkg: str):
    return sorted((ROOT / pkg).rglob("*.py"))


def rel(p: Path) -> str:
    return str(p.relative_to(ROOT))


def is_edge(path: str, edges) -> bool:
    return any(path == e or (e.endswith("/") and path.startswith(e)) for e in edges)


@pytest.mark.parametrize("pkg,forbidden", [("flightstack", "sitl"), ("sitl", "flightstack"),
                                           ("quadcommon", "flightstack"), ("quadcommon", "sitl")])
def test_packages_do_not_import_each_other(pkg, forbidden):
    bad = [rel(p) for p in files(pkg) if imports_of(p) & {forbidden, "closedloop", "groundstation"}]
    assert not bad, f"{pkg} imports {forbidden}, closedloop or groundstation: {bad}"


def test_the_edges_listed_exist():
    for e in EDGES:
        assert (ROOT / e).exists(), e


@pytest.mark.parametrize("pkg", ["flightstack", "sitl", "quadcommon"])
def test_every_module_but_the_edges_is_pure(pkg):
    checked = 0
    for p in files(pkg):
        if rel(p) == "quadcommon/fastmav.py":       # pymavlink for its definitions, nothing else
            bad = imports_of(p) & (TRANSPORT - {"pymavlink"})
            assert not bad, f"{rel(p)} imports {bad}"
            continue
        if is_edge(rel(p), EDGES):
            continue
        bad = imports_of(p) & TRANSPORT
        assert not bad, f"{rel(p)} imports {bad}: make it pure, or list it in EDGES with a reason"
        checked += 1
    assert checked > 3


def test_only_the_mavlink_edge_imports_pymavlink():
    users = {rel(p) for pkg in ("flightstack", "sitl", "quadcommon", "closedloop")
             for p in files(pkg) if "pymavlink" in imports_of(p)}
    assert users and all(is_edge(u, PYMAVLINK) for u in users), sorted(users)
