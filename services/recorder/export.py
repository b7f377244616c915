"""tandem export: a run's recording into a finished MCAP file or JSON lines.

Every complete record is recovered, also from a file cut by a kill or a full disk; what
was skipped (bytes at the cut, records by reason) is printed to stderr, and with --report
as JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .core.export import FORMATS, export_run


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="tandem export", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("src", help="a run directory (its run.mcap) or an MCAP file")
    p.add_argument("--out", required=True, help="the file to write (.mcap or .jsonl)")
    p.add_argument("--format", choices=FORMATS, default=None, help="default: from --out's suffix, else mcap")
    p.add_argument("--topics", default="", help="comma-separated topics (e.g. sim/truth,health); default all")
    p.add_argument("--robot", default="go2", help="robot name of the channels written (mcap)")
    p.add_argument("--report", default="", help="also write what was read and skipped here (JSON)")
    a = p.parse_args(argv)
    src = Path(a.src)
    if src.is_dir():
        src = src / "run.mcap"
    if not src.is_file():
        print(f"tandem export: error: no recording at {src}", file=sys.stderr)
        return 2
    fmt = a.format or ("jsonl" if a.out.endswith(".jsonl") else "mcap")
    topics = {t.strip() for t in a.topics.split(",") if t.strip()} or None
    try:
        rep = export_run(src, a.out, "jsonl" if fmt == "jsonl" else "mcap", topics, robot=a.robot)
    except OSError as exc:
        print(f"tandem export: error: {exc}", file=sys.stderr)
        return 1
    print(f"tandem export: {rep.describe()} -> {a.out}", file=sys.stderr)
    if a.report:
        Path(a.report).write_text(json.dumps(rep.as_dict(), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
