import atexit
import os
import shutil
import tempfile

os.environ.setdefault("JAX_PLATFORMS", "cpu")
# One persistent compilation cache per test run, new and empty: the first process to read
# this file (pytest, or xdist's controller) makes it, its workers and the tests' subprocesses
# inherit it, so a program that several test files (or processes) compile is compiled once.
# Never ~/.cache: a run does not depend on an earlier one. JAXSLIP_CACHE_DIR=off turns it off.
if "JAXSLIP_CACHE_DIR" not in os.environ:
    _CACHE = tempfile.mkdtemp(prefix="jaxslip-test-cache-")
    os.environ["JAXSLIP_CACHE_DIR"] = _CACHE
    atexit.register(shutil.rmtree, _CACHE, ignore_errors=True)
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from jaxslip import compile_cache  # noqa: E402

compile_cache.enable()  # before this process's first compile (JAX decides once)


@pytest.fixture
def rng():
    return np.random.default_rng(20261212)
