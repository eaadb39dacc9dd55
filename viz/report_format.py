"""Formatting shared by the benchmark reports: numbers and Markdown tables for report.md, JSON-safe values for
results.json (NaN and infinities are not JSON)."""
from __future__ import annotations

import math


def fmt(value: float | None, digits: int = 2) -> str:
    """A figure for a table: fixed digits; n/a for a missing or undefined value, inf for an infinite one."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    if isinstance(value, float) and math.isinf(value):
        return "inf"
    return f"{value:.{digits}f}"


def table(header: list[str], rows: list[list[str]]) -> list[str]:
    """A Markdown table as lines."""
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header), *("| " + " | ".join(r) + " |" for r in rows)]


def json_safe(value):
    """`value` with NaN as null and infinities as "inf"/"-inf", recursively through dicts, lists and tuples."""
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value
