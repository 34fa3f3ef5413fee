import numpy as np
import pytest

from fncf_exu.rotor.model import rotor_modal_model


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False, help="run the long variants too")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--runslow"):
        return
    skip = pytest.mark.skip(reason="long variant: pass --runslow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(scope="session")
def modes_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("modes-cache")


@pytest.fixture(scope="session")
def rotor50(modes_cache):
    """The default rotor with its 50 free-free modes."""
    return rotor_modal_model(50, cache_dir=modes_cache)


@pytest.fixture(scope="session")
def rotor10(rotor50):
    return rotor50.truncated(10)


@pytest.fixture
def rng():
    return np.random.default_rng(20261212)
