"""Layers point one way: flightstack never imports sitl and sitl never imports flightstack; the
pure layers import neither pymavlink nor socket (STYLE.md principle 7)."""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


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


@pytest.mark.parametrize("pkg,forbidden", [("flightstack", "sitl"), ("sitl", "flightstack"),
                                           ("quadcommon", "flightstack"), ("quadcommon", "sitl")])
def test_packages_do_not_import_each_other(pkg, forbidden):
    bad = [str(p.relative_to(ROOT)) for p in files(pkg) if imports_of(p) & {forbidden, "closedloop"}]
    assert not bad, f"{pkg} imports {forbidden} or closedloop: {bad}"


PURE = ["flightstack/control", "flightstack/mission", "flightstack/commander.py", "flightstack/navigator.py",
        "flightstack/core.py", "flightstack/params.py", "flightstack/offboard.py", "flightstack/estimator.py", "flightstack/inputs.py",
        "sitl/dynamics.py", "sitl/motors.py", "sitl/plant.py", "sitl/sensors.py",
        "sitl/disturbances.py", "quadcommon"]


# The one module of a pure layer that may import pymavlink: the sim link's fast codec, which
# both processes share and which derives its tables from pymavlink's generated classes. It
# does no I/O, so socket and the rest stay forbidden to it as well.
PYMAVLINK_ALLOWED = {"quadcommon/fastmav.py"}


@pytest.mark.parametrize("where", PURE)
def test_pure_layers_import_no_transport(where):
    path = ROOT / where
    paths = sorted(path.rglob("*.py")) if path.is_dir() else [path]
    assert paths
    for p in paths:
        rel = str(p.relative_to(ROOT))
        forbidden = {"pymavlink", "socket", "select", "selectors", "asyncio", "time"}
        if rel in PYMAVLINK_ALLOWED:
            forbidden.discard("pymavlink")
        bad = imports_of(p) & forbidden
        assert not bad, f"{rel} imports {bad}"


def test_the_pymavlink_exceptions_exist():
    """An exception for a file that is gone would quietly allow a new one of the same name."""
    for rel in PYMAVLINK_ALLOWED:
        assert (ROOT / rel).is_file(), rel
