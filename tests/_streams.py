"""Test helpers shared by the kill-and-resume tests of the tuning jobs."""


class KillAt:
    """A log stream that raises KeyboardInterrupt (a simulated kill) on the first line
    holding every one of ``parts`` (with no parts: the first line); the job then stops
    between two checkpoints."""

    def __init__(self, *parts):
        self.parts, self.lines = parts, []

    def write(self, s):
        self.lines.append(s)
        if all(p in s for p in self.parts):
            raise KeyboardInterrupt

    def flush(self):
        pass

    def isatty(self):
        return False
