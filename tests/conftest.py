import numpy as np
import pytest

from crestrl.config import load_config


@pytest.fixture
def single_leader():
    return load_config("single_leader")


@pytest.fixture(autouse=True)
def _raise_on_float_errors():
    old = np.seterr(all="raise", under="ignore")
    yield
    np.seterr(**old)
