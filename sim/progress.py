"""A plain progress bar on stderr (no dependency): redrawn in place on a terminal, a line every
10 % otherwise (so CI logs stay short); both say how long is left at the pace so far."""

from __future__ import annotations

import sys
import time

#: no estimate before this much is done: a first report after one step of thousands (the
#: workers' start included) once gave "~3701 min left" for a run that took 80 s
MIN_FRACTION_FOR_ESTIMATE = 0.02


class ProgressBar:
    def __init__(self, total: float, label: str = "", stream=None, enabled: bool = True,
                 min_interval_s: float = 0.2) -> None:
        self.total = max(float(total), 1e-12)
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.t0 = time.monotonic()
        self._last = 0.0
        self._last_decile = -1
        self.min_interval_s = min_interval_s
        self.done = 0.0

    def update(self, done: float) -> None:
        self.done = min(done, self.total)
        if not self.enabled:
            return
        now = time.monotonic()
        frac = self.done / self.total
        if self.tty:
            if now - self._last < self.min_interval_s and frac < 1.0:
                return
            self._last = now
            width = 30
            fill = round(frac * width)
            self.stream.write(f"\r{self.label} [{'#' * fill}{'.' * (width - fill)}] "
                              f"{100 * frac:5.1f} %  {now - self.t0:6.1f} s elapsed, "
                              f"{self.time_left(now)} ")
            self.stream.flush()
        else:
            decile = int(frac * 10)
            if decile != self._last_decile:
                self._last_decile = decile
                self.stream.write(f"{self.label} {10 * decile:3d} % ({now - self.t0:.1f} s, "
                                  f"{self.time_left(now)})\n")
                self.stream.flush()

    def time_left(self, now: float | None = None) -> str:
        """The estimate, from the pace so far: ``~42 s left``, ``~3 min left``, ``done``."""
        now = time.monotonic() if now is None else now
        frac = self.done / self.total
        if frac >= 1.0:
            return "done"
        if frac < MIN_FRACTION_FOR_ESTIMATE:  # the pace of the first few steps says little
            return "time left unknown"
        elapsed = now - self.t0
        left = elapsed / frac - elapsed
        return f"~{left:.0f} s left" if left < 120 else f"~{left / 60:.0f} min left"

    def advance(self, amount: float) -> None:
        self.update(self.done + amount)

    def close(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()
