import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import jaxslip  # noqa: E402,F401  (sets the XLA CPU threading workaround before JAX starts)


@pytest.fixture
def rng():
    return np.random.default_rng(20261212)
