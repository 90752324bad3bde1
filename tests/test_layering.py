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


@pytest.mark.parametrize("where", PURE)
def test_pure_layers_import_no_transport(where):
    path = ROOT / where
    paths = sorted(path.rglob("*.py")) if path.is_dir() else [path]
    assert paths
    for p in paths:
        bad = imports_of(p) & {"pymavlink", "socket", "select", "selectors", "asyncio", "time"}
        assert not bad, f"{p.relative_to(ROOT)} imports {bad}"
