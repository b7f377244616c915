"""Progress of long commands: a bar with an ETA on a terminal, plain lines when piped.

    with Progress(total=48, label="study") as p:
        for trial in trials:
            run(trial)
            p.advance(note=f"{trial.name}: reached")

On a terminal (the stream is a tty) the bar is tqdm's; otherwise one line per step,
``[study] 3/48 (6 %) 0:41 elapsed, ETA 10:12 - P01 shared: reached``, so a log file reads
well. The ETA is the mean time per completed step times the steps left.
"""

from __future__ import annotations

import sys
import time
from types import TracebackType
from typing import IO, Any


def _clock(s: float) -> str:
    s = max(0, int(round(s)))
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    return f"{h}:{m:02d}:{sec:02d}" if h else f"{m}:{sec:02d}"


class Progress:
    """Counts completed steps of a known total and shows elapsed time and the ETA."""

    def __init__(self, total: int, label: str, stream: IO[str] | None = None, enabled: bool = True) -> None:
        if total < 0:
            raise ValueError(f"Progress total must be >= 0, got {total}")
        self.total = total
        self.label = label
        self.done = 0
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self._t0 = time.monotonic()
        self._bar: Any = None
        if enabled and self._isatty():
            try:
                from tqdm import tqdm

                self._bar = tqdm(total=total, desc=label, file=self.stream, unit="step", dynamic_ncols=True)
            except ImportError:  # plain lines then
                self._bar = None

    def _isatty(self) -> bool:
        try:
            return bool(self.stream.isatty())
        except (AttributeError, ValueError):
            return False

    def eta_s(self) -> float | None:
        """Seconds left, or None before the first completed step."""
        if self.done == 0:
            return None
        per = (time.monotonic() - self._t0) / self.done
        return per * max(0, self.total - self.done)

    def line(self, note: str = "") -> str:
        elapsed = time.monotonic() - self._t0
        pct = 100.0 * self.done / self.total if self.total else 100.0
        eta = self.eta_s()
        eta_txt = "ETA --" if eta is None else f"ETA {_clock(eta)}"
        text = f"[{self.label}] {self.done}/{self.total} ({pct:.0f} %) {_clock(elapsed)} elapsed, {eta_txt}"
        return f"{text} - {note}" if note else text

    def advance(self, n: int = 1, note: str = "") -> None:
        self.done = min(self.total, self.done + n)
        if not self.enabled:
            return
        if self._bar is not None:
            if note:
                self._bar.set_postfix_str(note, refresh=False)
            self._bar.update(n)
        else:
            print(self.line(note), file=self.stream, flush=True)

    def write(self, text: str) -> None:
        """Other output while the bar shows (the bar is redrawn below it); a plain print when piped."""
        if self._bar is not None:
            self._bar.write(text, file=self.stream)
        else:
            print(text, file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
