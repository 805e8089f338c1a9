"""Thesis scenario trot-one (SPEC §7); see thesis_scenario.py."""

import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from thesis_scenario import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main("trot-one"))
