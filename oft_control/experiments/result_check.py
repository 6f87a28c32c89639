"""Does a result folder's ``summary.json`` agree with its ``result.npz``?

The figures of an experiment's index and comparison table are recomputed from the arrays
(`results.compute_metrics` on `results.load_result`); a folder whose summary states other
figures (hand-edited, or torn) is reported and re-run instead of being used.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from ..errors import OftError
from ..results.metrics import CHECKED_FIELDS, WALL_TIME
from ..results.storage import compute_metrics, load_result


def _same(a, b) -> bool:
    if a is None or b is None:       # summary.json writes NaN as null (strict JSON)
        other = b if a is None else a
        return other is None or (isinstance(other, float) and math.isnan(other))
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) \
            and not isinstance(a, bool) and not isinstance(b, bool):
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-300)
    return a == b


def checked_summary(folder: Path) -> dict:
    """The folder's summary with its metrics recomputed from ``result.npz``.

    Raises `OftError` naming the first field whose stored value differs from the arrays'
    (or why the folder cannot be read)."""
    folder = Path(folder)
    result = load_result(folder)
    summary = json.loads((folder / "summary.json").read_text())
    metrics = compute_metrics(result)
    for key in CHECKED_FIELDS:
        if key not in summary:
            raise OftError(f"{folder / 'summary.json'}: {key!r} is missing")
        if not _same(summary[key], metrics[key]):
            raise OftError(f"{folder / 'summary.json'}: {key} = {summary[key]!r} disagrees "
                           f"with result.npz ({metrics[key]!r})")
    return {**summary, **metrics, WALL_TIME.key: summary.get(WALL_TIME.key)}
