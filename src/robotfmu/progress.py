"""Progress inside long stages (the sweeps, the FMU build, the paper's runs): one line on stderr,
redrawn in place, and only when stderr is a terminal -- a log file or a CI run stays clean.

    report = Progress("T_s sweep")
    simulate_batch(..., progress=report)  # report(fraction [, detail])
    report.done()
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress"]


class Progress:
    """``Progress(label)(fraction, detail="")`` writes ``\\r<label>: 42% <detail>`` to
    ``stream`` (default stderr) at most every ``interval`` seconds, and at 100 %; ``done()``
    clears the line. ``enabled``: None = only if the stream is a terminal (``isatty()``)."""

    def __init__(
        self,
        label: str,
        stream: TextIO | None = None,
        *,
        enabled: bool | None = None,
        interval: float = 0.2,
    ) -> None:
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        if enabled is None:
            isatty = getattr(self.stream, "isatty", None)
            enabled = bool(isatty and isatty())
        self.enabled = enabled
        self.interval = interval
        self._last = -float("inf")
        self._width = 0

    def __call__(self, fraction: float, detail: str = "") -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if fraction < 1.0 and now - self._last < self.interval:
            return
        self._last = now
        pct = int(round(100.0 * min(max(float(fraction), 0.0), 1.0)))
        line = f"{self.label}: {pct:3d}%" + (f" {detail}" if detail else "")
        pad = " " * max(0, self._width - len(line))
        self.stream.write("\r" + line + pad)
        self.stream.flush()
        self._width = len(line)

    def done(self) -> None:
        """Clear the line (nothing is left behind in the terminal)."""
        if self.enabled and self._width:
            self.stream.write("\r" + " " * self._width + "\r")
            self.stream.flush()
            self._width = 0

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.done()
