"""The package a user installs: every package of the tree is in pyproject's list, the console
commands exist, and `pip install .` (not editable) gives working commands that find the
built-in missions from any folder."""
import subprocess
import sys
import tomllib
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_every_package_of_the_tree_is_listed():
    listed = set(PYPROJECT["tool"]["setuptools"]["packages"])
    mapped = PYPROJECT["tool"]["setuptools"]["package-dir"]
    found = set()
    for init in ROOT.rglob("__init__.py"):
        rel = init.parent.relative_to(ROOT)
        if rel.parts[0] in (".venv", "tests", "build") or rel.parts[0].startswith("."):
            continue
        name = ".".join(rel.parts)
        found.add(next((k for k, v in mapped.items() if v == name), name))
    assert found == listed


def test_console_commands_name_real_functions():
    import importlib
    scripts = PYPROJECT["project"]["scripts"]
    assert {"sitl-up", "sitl-fly", "sitl-paper", "sitl-bench"} <= set(scripts)
    for target in scripts.values():
        module, func = target.split(":")
        assert callable(getattr(importlib.import_module(module), func))


@pytest.mark.slow
def test_pip_install_gives_commands_that_find_the_missions(tmp_path):
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True, system_site_packages=False)
    py = env_dir / "bin" / "python"
    r = subprocess.run([str(py), "-m", "pip", "install", "--quiet", "--disable-pip-version-check",
                        "--no-deps", str(ROOT)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    # the dependencies come from the test environment, the package from the fresh install
    site = subprocess.run([sys.executable, "-c", "import numpy, os; print(os.path.dirname(os.path.dirname(numpy.__file__)))"],
                          capture_output=True, text=True).stdout.strip()
    (env_dir / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
     / "deps.pth").write_text(site + "\n")
    for cmd in ("sitl-up", "sitl-fly", "sitl-paper", "sitl-bench"):
        r = subprocess.run([str(env_dir / "bin" / cmd), "--help"], capture_output=True, text=True,
                           timeout=60, cwd=tmp_path)
        assert r.returncode == 0 and "usage" in r.stdout.lower(), (cmd, r.stderr[-500:])
    r = subprocess.run([str(py), "-c", "from quadcommon.missionfile import find_mission, load_mission; "
                        "print(len(load_mission(find_mission('spiral')).items))"],
                       capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert r.returncode == 0 and int(r.stdout) > 10, r.stderr
    assert str(ROOT) not in r.stdout
