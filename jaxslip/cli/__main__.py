"""``python -m jaxslip.cli``: the ``jaxslip`` command."""

import sys

from jaxslip.cli import main

sys.exit(main())
