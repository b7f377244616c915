"""Result tables for people: every number with its unit, and a sentence on every non-zero failure count.

print(quantity_table(res, PLANNER_UNITS))
for line in failure_sentences(res, PLANNER_FAILURES):
    print(line)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

__all__ = ["quantity_table", "failure_sentences", "fmt"]


def fmt(v: Any) -> str:
    """A value for a table: floats to 4 significant digits, lists and dicts compactly."""
    if isinstance(v, bool) or v is None:
        return {True: "yes", False: "no", None: "-"}[v]
    if isinstance(v, float):
        return "inf" if math.isinf(v) else ("nan" if math.isnan(v) else f"{v:.4g}")
    if isinstance(v, list | tuple):
        return "(" + ", ".join(fmt(x) for x in v) + ")"
    if isinstance(v, dict):
        return ", ".join(f"{k} {fmt(x)}" for k, x in v.items())
    return str(v)


def quantity_table(values: Mapping[str, Any], units: Mapping[str, tuple[str, str]]) -> str:
    """A markdown table ``| quantity | value | unit |``: the keys of ``units`` (key -> (meaning, unit))
    present in ``values``, in that order, then the remaining keys as they are (unit "-")."""
    rows = [(meaning, fmt(values[k]), unit or "-") for k, (meaning, unit) in units.items() if k in values]
    rows += [(k, fmt(v), "-") for k, v in values.items() if k not in units]
    w0 = max([len("quantity")] + [len(r[0]) for r in rows])
    w1 = max([len("value")] + [len(r[1]) for r in rows])
    out = [f"| {'quantity':<{w0}} | {'value':>{w1}} | unit |", f"|{'-' * (w0 + 2)}|{'-' * (w1 + 1)}:|------|"]
    out += [f"| {a:<{w0}} | {b:>{w1}} | {c} |" for a, b, c in rows]
    return "\n".join(out)


def failure_sentences(values: Mapping[str, Any], sentences: Mapping[str, str]) -> list[str]:
    """For each key of ``sentences`` whose count in ``values`` is non-zero, its sentence with ``{n}``
    filled in (e.g. "3 solves failed: ..."); nothing for a zero count."""
    out = []
    for k, text in sentences.items():
        n = values.get(k)
        if isinstance(n, bool):
            n = int(n)
        if isinstance(n, int | float) and n:
            out.append(text.format(n=n if isinstance(n, int) else fmt(n)))
    return out
