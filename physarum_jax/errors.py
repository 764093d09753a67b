"""One exception type for bad user input, so the CLI can print one clear line."""


class InputError(ValueError):
    """Bad input: names the file (or argument), the problem and, where it applies, where."""

    def __init__(self, source, problem, where=None):
        self.source = str(source)
        self.problem = problem
        self.where = where
        loc = f" at {where}" if where else ""
        super().__init__(f"{self.source}: {problem}{loc}")
