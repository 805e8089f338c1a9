"""The README's commands are the ones CI and users run."""

import re
from pathlib import Path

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


def test_cli_scenario_list_matches_library():
    from jaxslip import cli
    from jaxslip.model import scenarios

    assert cli._scenario_names() == scenarios.SCENARIOS
