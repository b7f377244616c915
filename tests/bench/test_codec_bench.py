"""``tandem bench codec`` runs and reports both codecs for every timed message (no speed asserted)."""

from __future__ import annotations

import json
import subprocess
import sys


def test_bench_codec_reports_both_codecs_per_message():
    out = subprocess.run(
        [sys.executable, "-m", "deploy.cli", "bench", "codec", "--json", "--batches", "2", "--batch", "5"],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    doc = json.loads(out.stdout)
    assert set(doc) >= {"median_ms", "baseline_median_ms", "ratio", "per_type_us"}
    for name in ("LowState", "BaseState", "LowCmd", "SimTruth", "Clock", "LocoPlan"):
        row = doc["per_type_us"][name]
        assert row["bytes"] > 0
        for k in ("decode_us", "decode_generic_us", "encode_us", "encode_generic_us"):
            assert row[k] > 0
