import numpy as np
import pytest

import tfenv  # noqa: F401  (registers the environments)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
