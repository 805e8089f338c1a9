"""The one exception type for user mistakes (bad files, fields, values).

Library code raises ``InputError``; ``jaxslip.cli`` turns it into one line on
stderr and exit status 2, never a traceback.
"""

import re


class InputError(ValueError):
    """A user-supplied file, field or value is unusable.

    Args:
      source: the file (or other origin, e.g. ``"--rollouts"``) at fault.
      field: the key, column or option inside it, or None.
      problem: what is wrong, in words a user can act on.
    """

    def __init__(self, source: str, field: str | None, problem: str):
        self.source = str(source)
        self.field = None if field is None else re.sub(r"\s*\n\s*", " ", str(field))
        field = self.field
        # one line: a wrapped library message (a YAML or zip error) may hold several
        self.problem = re.sub(r"\s*\n\s*", " ", str(problem)).strip()
        problem = self.problem
        where = f"{self.source}: {field}" if field else self.source
        super().__init__(f"{where}: {problem}")
