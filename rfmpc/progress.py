"""A dependency-free progress line for long commands: on a terminal it rewrites one line of
standard error; when standard error is piped or redirected it prints nothing."""

from __future__ import annotations

import sys


class Progress:
    """``with Progress(total, label) as bar: ... bar.update(note)``; ``total`` stages in all."""

    def __init__(self, total: int, label: str) -> None:
        self.total, self.label, self.done = int(total), label, 0
        self.enabled = sys.stderr.isatty()

    def __enter__(self) -> Progress:
        self._show("")
        return self

    def update(self, note: str = "") -> None:
        """One more stage done; ``note`` says what comes next."""
        self.done += 1
        self._show(note)

    def _show(self, note: str) -> None:
        if self.enabled:
            sys.stderr.write(f"\r\x1b[2K{self.label} {self.done}/{self.total} {note}")
            sys.stderr.flush()

    def __exit__(self, *exc) -> None:
        if self.enabled:
            sys.stderr.write("\r\x1b[2K")
            sys.stderr.flush()
