"""Module boundaries (ARCHITECTURE.md): the runtime runs without MuJoCo or the simulator.

* importing the runtime's path (``jaxslip.robots``, ``jaxslip.detect`` and every
  module of it, ``jaxslip.estimate``, the kinematics and contact of
  ``jaxslip.model``, ``jaxslip.logs``) and reading every shipped config into a
  ``StreamingDetector`` loads neither ``mujoco`` nor ``mujoco.mjx`` (a fresh
  interpreter; ``test_deploy.py`` runs a whole detection with MuJoCo blocked);
* statically: in ``jaxslip/robots`` only the MuJoCo side (``build.py``, ``mjcf.py``)
  imports ``mujoco``, and each module imports at module level only the modules
  after it in ``ROBOTS_ORDER``; no module of ``jaxslip/detect`` or
  ``jaxslip/estimate`` imports ``mujoco`` or ``jaxslip.model.simulate``.
"""

import ast
import json
import pathlib
import subprocess
import sys

PACKAGE = pathlib.Path(__file__).resolve().parent.parent / "jaxslip"
#: ``jaxslip.robots``'s modules, each importing (at module level) only those after it.
ROBOTS_ORDER = ("spec", "build", "mjcf", "robot", "defaults")
#: The modules of ``jaxslip.robots`` that use MuJoCo (inside their functions).
MUJOCO_SIDE = ("build", "mjcf")
FORBIDDEN = ("mujoco", "mujoco.mjx", "jaxslip.model.simulate")

RUNTIME = """
import importlib, json, pkgutil, sys
import jaxslip.robots, jaxslip.detect, jaxslip.estimate, jaxslip.model, jaxslip.logs
from jaxslip import configs
from jaxslip.detect import runtime
for pkg in (jaxslip.detect, jaxslip.estimate):
    for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
        importlib.import_module(info.name)
for name in configs.shipped():
    runtime.StreamingDetector(runtime.load_config(name))
print(json.dumps(sorted(sys.modules)))
"""


def test_the_runtime_path_loads_no_mujoco():
    proc = subprocess.run([sys.executable, "-c", RUNTIME], capture_output=True, text=True,
                          timeout=600)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    loaded = set(json.loads(proc.stdout.strip().splitlines()[-1]))
    assert "jaxslip.detect.runtime" in loaded and "jaxslip.robots.robot" in loaded
    assert not loaded & set(FORBIDDEN), sorted(loaded & set(FORBIDDEN))


def _imports(path: pathlib.Path, top_level_only: bool = False) -> set[str]:
    """The modules a file imports (``from a.b import c``: ``a.b`` and ``a.b.c``), absolute."""
    tree = ast.parse(path.read_text())
    package = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts[:-1])
    nodes = tree.body if top_level_only else ast.walk(tree)
    out = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            out |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from the file's package up
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parts, *([base] if base else [])])
            out |= {base} | {f"{base}.{alias.name}" for alias in node.names}
    return out


def _names(imported: set[str], prefixes) -> set[str]:
    """The imported modules that are one of ``prefixes`` or inside one."""
    return {m for m in imported for p in prefixes if m == p or m.startswith(p + ".")}


def test_only_the_mujoco_side_of_robots_imports_mujoco():
    files = sorted((PACKAGE / "robots").rglob("*.py"))
    assert {p.stem for p in files} >= {*ROBOTS_ORDER, "__init__"}
    for path in files:
        if path.parent == PACKAGE / "robots" and path.stem in MUJOCO_SIDE:
            continue
        assert not _names(_imports(path), ["mujoco"]), path


def test_robots_modules_import_only_those_after_them():
    for k, stem in enumerate(ROBOTS_ORDER):
        path = PACKAGE / "robots" / f"{stem}.py"
        inside = _names(_imports(path, top_level_only=True), ["jaxslip.robots"])
        named = {m.split(".")[2] for m in inside if m.count(".") >= 2} & set(ROBOTS_ORDER)
        assert named <= set(ROBOTS_ORDER[k + 1 :]), (stem, sorted(named))


def test_detect_and_estimate_import_neither_mujoco_nor_the_simulator():
    files = [p for d in ("detect", "estimate") for p in sorted((PACKAGE / d).rglob("*.py"))]
    assert files
    for path in files:
        bad = _names(_imports(path), ["mujoco", "jaxslip.model.simulate"])
        assert not bad, (path, sorted(bad))
