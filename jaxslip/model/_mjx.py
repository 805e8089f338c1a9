"""Imports ``mujoco.mjx`` quietly.

mujoco-mjx prints "Failed to import warp" on stdout when its optional Warp
backend is absent; jaxslip uses MJX's JAX implementation, so the message is
noise in our command-line output.
"""

import contextlib
import io

with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx  # noqa: F401

__all__ = ["mjx"]
