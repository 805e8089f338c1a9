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
# The tests' programs are tiny and each compiles once: LLVM's optimisation of the CPU code costs
# more than it saves. At level 0 the whole run took 13.3 min against 18.8 min (CPU time 24 vs
# 35 min, 2 cores, 2026-12-17); XLA's own (HLO) passes are unchanged, float32 sums may come out
# in another order (the frozen tests' float32 tolerances allow for it). The tests pass at both
# levels; JAXSLIP_TEST_XLA_OPT=default runs them at XLA's default.
if os.environ.get("JAXSLIP_TEST_XLA_OPT", "0") != "default":
    _flags = os.environ.get("XLA_FLAGS", "")
    if "--xla_backend_optimization_level" not in _flags:
        os.environ["XLA_FLAGS"] = f"{_flags} --xla_backend_optimization_level=0".strip()
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from jaxslip import compile_cache  # noqa: E402

compile_cache.enable()  # before this process's first compile (JAX decides once)


@pytest.fixture
def rng():
    return np.random.default_rng(20261212)


# The longest test files first (measured, CI 2026-12-23): `-n 2 --dist loadfile` hands a
# worker one file at a time in collection order, so a long file collected last (test_tune,
# test_walking, ... sort late) leaves the other worker idle at the end. Longest first
# (LPT) keeps the two busy to the end; the tests themselves do not depend on their order.
_LONGEST_FIRST = (
    "test_sharding.py", "test_distributed.py", "test_simulate.py", "test_tune.py",
    "test_demo.py", "test_walking.py", "test_robots.py", "test_frozen.py", "test_operating.py",
    "test_estimate.py", "test_robustness.py", "test_randomize.py", "test_dataset_integrity.py",
    "test_export_cpp.py", "test_signals.py", "test_contact_dynamic.py", "test_physics.py",
)  # fmt: skip


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(_LONGEST_FIRST)}
    order = {id(item): k for k, item in enumerate(items)}
    items.sort(key=lambda it: (rank.get(it.path.name, len(rank)), order[id(it)]))
