import os

import pytest

from tests.sitl_harness import Pair


@pytest.fixture
def pair_factory():
    made = []

    def make(**kw):
        p = Pair(**kw)
        made.append(p)
        return p

    yield make
    for p in made:
        p.close()


@pytest.fixture
def pair(pair_factory):
    return pair_factory()


@pytest.fixture(autouse=True, scope="session")
def _flight_logs_in_a_temporary_folder(tmp_path_factory):
    """Every flight controller the tests start keeps its onboard logs out of the user's folder
    (flightstack/flightlog.py's default follows XDG_DATA_HOME)."""
    old = os.environ.get("XDG_DATA_HOME")
    os.environ["XDG_DATA_HOME"] = str(tmp_path_factory.mktemp("xdg-data"))
    yield
    if old is None:
        os.environ.pop("XDG_DATA_HOME", None)
    else:
        os.environ["XDG_DATA_HOME"] = old
