"""The job's messages: notes and progress bars on a stream chosen when the job runs
(default ``sys.stderr`` as it is then, so a redirected or captured stderr is honoured)."""

from __future__ import annotations

import sys


class Log:
    """Notes and progress lines on ``stream`` (None: the current ``sys.stderr``)."""

    def __init__(self, stream=None):
        self._stream = stream

    @property
    def stream(self):
        return sys.stderr if self._stream is None else self._stream

    def note(self, text: str) -> None:
        print(text, file=self.stream, flush=True)

    def progress(self, label: str, i: int, total: int, text: str) -> None:
        """``label [####----] i/total text``: redrawn in place on a terminal, else one
        line per call."""
        stream = self.stream
        tty = stream.isatty()
        width = 24
        filled = int(width * i / max(total, 1))
        line = f"{label} [{'#' * filled}{'-' * (width - filled)}] {i}/{total} {text}"
        stream.write(("\r" + line) if tty else line + "\n")
        if tty and i == total:
            stream.write("\n")
        stream.flush()
