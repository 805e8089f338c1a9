"""Detector configs shipped with jaxslip: each robot's recommended detector (issue 21).

``hyq.json`` and ``go1.json`` are SPEC §12 configs of the slip-aware state estimator
(SPEC §11), tuned on simulated rollouts of that robot and set to an event-level
operating point (``jaxslip.tune.operating``); each file's ``provenance`` says on which
data, seeds and device, and what it measured on held-out rollouts of another seed.

A shipped config is addressed by its name wherever a config path is accepted
(``jaxslip detect --config hyq LOG``, ``jaxslip evaluate --config go1 ...``, ``sweep``,
``export --cpp``, ``jaxslip.detect.config.load_config(NAME)``); an existing file of
that name wins. Light: the standard library only (``--help`` lists the names).
"""

import os
import pathlib

from jaxslip.errors import InputError

SHIPPED_DIR = pathlib.Path(__file__).resolve().parent


def shipped() -> tuple[str, ...]:
    """Names of the shipped configs (``jaxslip/configs/NAME.json``), sorted."""
    return tuple(sorted(p.stem for p in SHIPPED_DIR.glob("*.json")))


def resolve(name_or_path: str | os.PathLike) -> pathlib.Path:
    """The config file of ``name_or_path``: an existing file, else a shipped config's.

    Raises:
      InputError: neither an existing file nor a shipped config's name (the message
        lists the shipped names).
    """
    text = os.fspath(name_or_path)
    path = pathlib.Path(text)
    if path.exists():
        return path
    if text in shipped():
        return SHIPPED_DIR / f"{text}.json"
    raise InputError(text, None, "cannot read config: no such file, nor a shipped config "
                     f"(shipped: {', '.join(shipped())})")  # fmt: skip


__all__ = ["SHIPPED_DIR", "resolve", "shipped"]
