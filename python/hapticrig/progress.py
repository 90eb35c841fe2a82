"""A small progress bar for long steps (stderr; plain lines when not a TTY)."""

from __future__ import annotations

import sys
import time
from types import TracebackType
from typing import TextIO

__all__ = ["Progress"]


class Progress:
    """Progress of one long step, as a bar on a terminal or lines in a log.

    Parameters
    ----------
    label : str
        What the step does, e.g. ``"identify: trial"``.
    total : int
        Number of units of work.
    stream : file, optional
        Where to draw (default ``sys.stderr``).
    enabled : bool
        False draws nothing (``--quiet``).

    Examples
    --------
    >>> with Progress("validate", total=3, enabled=False) as bar:
    ...     for _ in range(3):
    ...         bar.advance()
    """

    def __init__(
        self, label: str, total: int, *, stream: TextIO | None = None, enabled: bool = True
    ) -> None:
        if total < 0:
            raise ValueError(f"progress total must be >= 0, got {total}")
        self.label = label
        self.total = total
        self.done = 0
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._start = time.monotonic()
        self._last_line = -1.0

    def __enter__(self) -> Progress:
        self._draw(force=True)
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.finish(ok=exc_type is None)

    @property
    def elapsed_s(self) -> float:
        return time.monotonic() - self._start

    def advance(self, units: int = 1, note: str = "") -> None:
        """Mark ``units`` more done; ``note`` is shown beside the bar."""
        self.done = min(self.total, self.done + units)
        self._draw(note=note)

    def finish(self, *, ok: bool = True) -> None:
        if not self.enabled:
            return
        status = "done" if ok else "stopped"
        end = f"{self.label}: {status} {self.done}/{self.total} in {self.elapsed_s:.1f} s"
        if self._tty:
            self.stream.write("\r\033[K" + end + "\n")
        else:
            self.stream.write(end + "\n")
        self.stream.flush()

    def _draw(self, note: str = "", force: bool = False) -> None:
        if not self.enabled:
            return
        frac = self.done / self.total if self.total else 1.0
        if self._tty:
            width = 30
            filled = int(round(frac * width))
            bar = "#" * filled + "." * (width - filled)
            text = f"\r\033[K{self.label} [{bar}] {self.done}/{self.total} {self.elapsed_s:5.1f} s"
            self.stream.write(text + (f"  {note}" if note else ""))
            self.stream.flush()
            return
        # Not a terminal: one line at most every 2 s (and at the start).
        now = self.elapsed_s
        if force or now - self._last_line >= 2.0:
            self._last_line = now
            suffix = f" ({note})" if note else ""
            self.stream.write(f"{self.label}: {self.done}/{self.total}{suffix}\n")
            self.stream.flush()
