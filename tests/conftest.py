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
