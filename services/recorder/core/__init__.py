"""Recording (MCAP) and run summaries, pure of Zenoh."""

from .mcap_io import SCHEMA_ENCODING, McapRecorder, read_run
from .summary import summarize

__all__ = ["SCHEMA_ENCODING", "McapRecorder", "read_run", "summarize"]
