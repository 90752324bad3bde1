# Sourced by the scripts in this folder: make sure .venv exists and holds this
# package with its test, plot and ray extras, then put it first on PATH.
# Re-installs only when pyproject.toml changes (a stamp records its hash).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"

find_python() {
    for py in "${PYTHON:-}" python3.13 python3.12 python3.11 python3; do
        [ -n "$py" ] || continue
        if command -v "$py" >/dev/null 2>&1 &&
           "$py" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)' 2>/dev/null; then
            echo "$py"; return 0
        fi
    done
    echo "error: Python 3.11 or newer is needed (set PYTHON=/path/to/python3.11)" >&2
    return 1
}

if [ ! -x "$VENV/bin/python" ]; then
    PY="$(find_python)"
    echo "setting up $VENV with $PY ..." >&2
    "$PY" -m venv "$VENV"
fi
# MAVProxy (for tests/test_clients.py) goes in without its declared dependencies, which pull
# ~1.3 GB of map/GUI packages; its console needs only what the test extra lists. The pin is
# part of the stamp, so changing it reinstalls too.
MAVPROXY="MAVProxy==1.8.75"
# MAVSDK-Python's classic API (mavsdk<4, gRPC with a bundled mavsdk_server) cannot share an
# environment with mavsdk 4 (same package name): it goes to its own folder, which the
# classic-API tests put on a child's PYTHONPATH (tests/clients/).
MAVSDK_CLASSIC="mavsdk<4"
STAMP="$VENV/.installed-$( (cat "$ROOT/pyproject.toml"; echo "$MAVPROXY $MAVSDK_CLASSIC") | sha1sum | cut -c1-12)"
if [ ! -f "$STAMP" ]; then
    echo "installing the package and its extras into $VENV ..." >&2
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -e "$ROOT[test,plot,ray]" >&2
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps "$MAVPROXY" >&2
    rm -rf "$VENV/mavsdk-classic"
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --target "$VENV/mavsdk-classic" \
        "$MAVSDK_CLASSIC" >&2
    rm -f "$VENV"/.installed-*
    touch "$STAMP"
fi
export PATH="$VENV/bin:$PATH"
# Byte-code caches go to .venv/pycache, not next to the sources: the tree stays clean, and the
# processes a script starts do not compile every module of the project again (about 0.15 s
# of start-up per process here; PYTHONDONTWRITEBYTECODE, used before, recompiled every time).
unset PYTHONDONTWRITEBYTECODE
export PYTHONPYCACHEPREFIX="$VENV/pycache"
cd "$ROOT"
