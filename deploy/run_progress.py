"""The progress of a ``tandem up`` run: stack time reached of the run's time limit, with an ETA.

Steps are whole seconds of stack time (from the sim's truth, else the newest health's stack
time), shown with :class:`deploy.progress.Progress`: a bar on a terminal, a plain line per
second of stack time when piped. A run without a time limit (``--duration 0`` on an endless
scenario) keeps the plain status line.
"""

from __future__ import annotations

import math
import sys
from typing import IO, Any

from .progress import Progress

__all__ = ["RunProgress", "stack_seconds"]


def stack_seconds(board: Any) -> float:
    """The stack time the run reached [s]: the sim's truth, or the newest health's."""
    t = board.truth
    if t is not None:
        return float(t.header.stamp_ns) / 1e9
    return float(board.stack_time_s())


class RunProgress:
    def __init__(self, duration_s: float, enabled: bool = True, stream: IO[str] | None = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.bar: Progress | None = None
        if duration_s > 0:
            self.bar = Progress(total=max(1, math.ceil(duration_s)), label="run", stream=self.stream, enabled=enabled)

    def show(self, board: Any, line: str, rows: list[str]) -> None:
        """One look: advance to the stack time reached (note: the status line), print the table rows."""
        bar = self.bar
        if bar is None:
            out = ([f"[tandem] {line}"] if line and self.enabled else []) + rows
            if out:
                print("\n".join(out), file=self.stream, flush=True)
            return
        for r in rows:
            bar.write(r)
        reached = min(bar.total, int(stack_seconds(board)))
        if reached > bar.done:
            note = line.split("  ", 1)[1].strip() if "  " in line else ""  # the line without its "t = ..."
            bar.advance(reached - bar.done, note=note)

    def write(self, line: str) -> None:
        """Another line while the bar shows (the bar redrawn below it); a plain line otherwise."""
        if self.bar is not None:
            self.bar.write(line)
        else:
            print(line, file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
