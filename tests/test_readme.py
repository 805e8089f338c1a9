"""The README's commands are the ones CI and users run."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]


def _bash_blocks(text):
    return re.findall(r"```bash\n(.*?)```", text, flags=re.S)


def test_ci_runs_exactly_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    test_section = readme[readme.index("**Run the tests**") :]
    command = _bash_blocks(test_section)[0].strip()
    ci = [
        line
        for line in (ROOT / ".ci" / "run").read_text().splitlines()
        if line.strip() and not line.startswith("#") and not line.startswith(("set ", "cd "))
    ]
    assert ci == [command]


def test_cli_choices_are_the_library_tables():
    from jaxslip import cli
    from jaxslip.model import physics, scenarios

    assert cli._args.SCENARIOS == tuple(scenarios.SCENARIOS)
    assert cli._args.PHYSICS == tuple(physics.BACKENDS)
    parser = cli._build_parser()
    for name in scenarios.SCENARIOS:
        assert parser.parse_args(["simulate", "--scenario", name, "--out", "x"]).scenario == name
    for name in physics.BACKENDS:
        assert parser.parse_args(["simulate", "--scenario", "random", "--out", "x",
                                  "--physics", name]).physics == name  # fmt: skip
    with pytest.raises(SystemExit):
        parser.parse_args(["simulate", "--scenario", "walk-on-water", "--out", "x"])


def test_readme_protocol_example_runs(tmp_path, monkeypatch):
    import numpy as np
    from _detect_data import synthetic_log

    from jaxslip.detect import runtime

    readme = (ROOT / "README.md").read_text()
    section = readme[readme.index("## Detectors: one protocol") :]
    code = re.findall(r"```python\n(.*?)```", section, flags=re.S)[0]
    log = synthetic_log(np.random.default_rng(0))
    monkeypatch.chdir(tmp_path)
    scope = {"log": {k: v for k, v in log.items() if k != "label"}}
    exec(compile(code, "README.md", "exec"), scope)  # noqa: S102
    assert scope["hard"].shape == (400, 4) and scope["hard"].any()
    assert float(abs(scope["soft"] - scope["hard"]).mean()) < 0.05
    assert runtime.load_config(tmp_path / "thesis.json").detector == "thesis"
