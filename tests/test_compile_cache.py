"""The persistent compilation cache: where it goes, how it is turned off, that it is used."""

import os
import pathlib
import subprocess
import sys

from jaxslip import compile_cache


def test_cache_dir_from_the_environment(tmp_path):
    home = {"XDG_CACHE_HOME": str(tmp_path)}
    assert compile_cache.cache_dir(home) == tmp_path / "jaxslip" / "xla"
    assert compile_cache.cache_dir({**home, "JAXSLIP_CACHE_DIR": "/x/y"}) == pathlib.Path("/x/y")
    for off in ("off", "0", "", "none", "OFF"):
        assert compile_cache.cache_dir({**home, "JAXSLIP_CACHE_DIR": off}) is None
    # JAX's own setting wins
    env = {**home, "JAXSLIP_CACHE_DIR": "off", "JAX_COMPILATION_CACHE_DIR": "/j"}
    assert compile_cache.cache_dir(env) == pathlib.Path("/j")
    default = compile_cache.cache_dir({"HOME": "/h"})
    assert default.parts[-2:] == ("jaxslip", "xla")


def test_a_second_process_loads_what_the_first_compiled(tmp_path):
    """Process 1 compiles and writes the cache; process 2 finds the entry instead of compiling.

    The program compiles in milliseconds: with the library's threshold
    (``MIN_COMPILE_S``) small programs are cached too.
    """
    code = (
        "import sys, jax, jax.numpy as jnp\n"
        "from jaxslip import compile_cache\n"
        "folder = compile_cache.enable()\n"
        "from jax._src import compilation_cache as cc\n"
        "hits = []\n"
        "orig = cc.get_executable_and_time\n"
        "def spy(*a, **k):\n"
        "    r = orig(*a, **k)\n"
        "    hits.append(r[0] is not None)\n"
        "    return r\n"
        "cc.get_executable_and_time = spy\n"
        "f = jax.jit(lambda x: jnp.sin(x) @ x.T + 1.0)\n"
        "f(jnp.ones((8, 8))).block_until_ready()\n"
        "print(folder, any(hits))\n"
    )
    env = {**os.environ, "JAXSLIP_CACHE_DIR": str(tmp_path / "cache"), "JAX_PLATFORMS": "cpu"}
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    runs = [
        subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
        for _ in range(2)
    ]
    for r in runs:
        assert r.returncode == 0, r.stderr
    (folder1, hit1), (_, hit2) = (r.stdout.split() for r in runs)
    assert folder1 == str(tmp_path / "cache")
    assert any((tmp_path / "cache").iterdir())
    assert (hit1, hit2) == ("False", "True")


def test_off_leaves_the_cache_off(tmp_path):
    code = (
        "import jax\nfrom jaxslip import compile_cache\n"
        "print(compile_cache.enable(), jax.config.jax_compilation_cache_dir)\n"
    )
    env = {**os.environ, "JAXSLIP_CACHE_DIR": "off", "JAX_PLATFORMS": "cpu"}
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["None", "None"]
