"""A run's recording out again: every message :func:`read_run` recovers, into a finished
MCAP file (indexed, with its footer: readable by any MCAP tool, also when the original was
cut by a kill or a full disk) or into JSON lines (one message per line)."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any, Literal

import numpy as np

import shared_msgs

from .mcap_io import ReadReport, read_run

__all__ = ["export_run", "message_to_dict", "FORMATS"]

FORMATS = ("mcap", "jsonl")


def message_to_dict(msg: Any) -> dict[str, Any]:
    """A message as plain JSON values: its type, the header's fields, arrays as nested lists."""
    out: dict[str, Any] = {"type": type(msg)._wire_name}
    for f in dataclasses.fields(msg):
        v = getattr(msg, f.name)
        if f.name == "header":
            out["header"] = {"stamp_ns": v.stamp_ns, "seq": v.seq, "source": v.source}
        elif isinstance(v, np.ndarray):
            out[f.name] = v.tolist()
        else:
            out[f.name] = v
    return out


def export_run(
    src: str | Path | Iterable[str | Path],
    out: str | Path,
    fmt: Literal["mcap", "jsonl"] = "mcap",
    topics: set[str] | None = None,
    robot: str = "go2",
) -> ReadReport:
    """Write every message recovered from ``src`` (one recording or the segments of a run) to ``out``.

    MCAP: channels ``tandem/<robot>/<topic>`` as the recorder writes them. Returns what was
    read and skipped; the output is written whole or not at all (a temporary file renamed).
    """
    if fmt not in FORMATS:
        raise ValueError(f"export format {fmt!r} is not one of {', '.join(FORMATS)}")
    report = ReadReport()
    out = Path(out)
    tmp = out.with_name(out.name + ".part")
    msgs = read_run(src, topics, report=report)
    try:
        if fmt == "jsonl":
            with open(tmp, "w") as f:
                for name, msg in msgs:
                    f.write(json.dumps({"topic": name, **message_to_dict(msg)}) + "\n")
        else:
            from .mcap_io import McapRecorder

            rec = McapRecorder(tmp)
            for name, msg in msgs:
                rec.add(f"tandem/{robot}/{name}", shared_msgs.encode(msg))
            if not rec.close():
                raise OSError(f"writing {tmp}: {rec.write_error}")
        tmp.replace(out)
    finally:
        tmp.unlink(missing_ok=True)
    return report
