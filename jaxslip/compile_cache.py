"""JAX's persistent compilation cache for jaxslip's programs.

The rollout, the tuner and the detectors compile for tens of seconds each
(about 30 s for one rollout chunk on an H100). With the cache on, a second
process with the same shapes, versions and device loads the compiled
programs from disk instead of compiling them again.

Where: the environment variable ``JAXSLIP_CACHE_DIR`` (``CACHE_ENV``) names
the folder; unset, it is ``$XDG_CACHE_HOME/jaxslip/xla`` (by default
``~/.cache/jaxslip/xla``); ``off`` (or ``0``, ``none``, empty) turns the
cache off. JAX's own ``JAX_COMPILATION_CACHE_DIR``, when set, wins. Entries
are keyed by JAX on the program, the compile options, the jax/jaxlib versions
and the device, so a stale entry is never used; delete the folder to reclaim
the space.
"""

import os
import pathlib

CACHE_ENV = "JAXSLIP_CACHE_DIR"
OFF = ("", "0", "off", "none", "false", "no")
# cache every program, the small ones too [s of compile time]. JAX's default (1 s)
# leaves out the ~200 small programs of a run (PRNG splits, scenario sampling,
# metrics), and they are what a warm run then spends its time compiling: CPU,
# `jaxslip tune --simulate` of 4 x 0.5 s, warm: 29.1 s with 1 s, 17.7 s with 0
# (compile time in the process 13.0 -> 2.0 s; BENCHMARKS.md, issue 13)
MIN_COMPILE_S = 0.0


def default_dir(env: dict | None = None) -> pathlib.Path:
    """``$XDG_CACHE_HOME/jaxslip/xla``, or ``~/.cache/jaxslip/xla``."""
    env = os.environ if env is None else env
    root = env.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return pathlib.Path(root) / "jaxslip" / "xla"


def cache_dir(env: dict | None = None) -> pathlib.Path | None:
    """The cache folder the environment asks for (None: off).

    Args:
      env: environment mapping (default: ``os.environ``).
    """
    env = os.environ if env is None else env
    if env.get("JAX_COMPILATION_CACHE_DIR"):
        return pathlib.Path(env["JAX_COMPILATION_CACHE_DIR"])
    if CACHE_ENV not in env:
        return default_dir(env)
    value = env[CACHE_ENV].strip()
    return None if value.lower() in OFF else pathlib.Path(value).expanduser()


def enable(path: str | os.PathLike | None = None) -> pathlib.Path | None:
    """Turns the persistent compilation cache on (before the first compile).

    JAX decides once per process, at its first compile, whether the cache is
    used, so call this first thing (``jaxslip.cli`` does). A folder that
    cannot be created turns the cache off rather than failing the run.

    Args:
      path: cache folder; default ``cache_dir()`` (``JAXSLIP_CACHE_DIR``).

    Returns:
      The folder in use, or None when the cache is off.
    """
    import jax

    folder = cache_dir() if path is None else pathlib.Path(path)
    if folder is None:
        return None
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", os.fspath(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_S)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return folder
