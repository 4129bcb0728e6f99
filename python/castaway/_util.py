"""Small helpers of the castaway package (no model code: that is all in Rust)."""

from __future__ import annotations

import csv
import io
from typing import Any, Dict

import numpy as np


def json_default(obj: Any) -> Any:
    """JSON encoding of numpy arrays and scalars (``json.dumps(default=...)``)."""
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def _column(values: list) -> np.ndarray:
    """One CSV column as a numpy array: int64, float64 (empty cells NaN), bool, or str."""
    if all(v in ("true", "false") for v in values) and values:
        return np.array([v == "true" for v in values], dtype=bool)
    try:
        return np.array([int(v) for v in values], dtype=np.int64)
    except ValueError:
        pass
    try:
        return np.array([float(v) if v != "" else np.nan for v in values], dtype=np.float64)
    except ValueError:
        return np.array(values, dtype=object)


def parse_csv(text: str) -> Dict[str, np.ndarray]:
    """A CSV table (castaway's bytes) as a dict of column name -> numpy array."""
    reader = csv.reader(io.StringIO(text))
    header = next(reader, [])
    rows = list(reader)
    cols = list(zip(*rows)) if rows else [() for _ in header]
    return {name: _column(list(col)) for name, col in zip(header, cols)}
