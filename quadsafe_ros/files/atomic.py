"""The one atomic writer of the project's JSON files (GAINS.json, PLAN.json, CERT.json).

The document goes to a temporary file in the same folder and is renamed over the
target (``os.replace`` is atomic on POSIX and Windows), so an interrupted run never
leaves a half-written file under the real name, and a reader sees the old file or the
new one. NaN and infinities are refused: JSON has none, and a bound that is NaN must
never reach a node.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

__all__ = ["write_json_atomic"]


def write_json_atomic(path: str | os.PathLike[str], doc: Mapping[str, Any], indent: int = 2) -> Path:
    """Write ``doc`` as JSON (NaN refused) to a temporary name and rename it over ``path``."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=out.name + ".", suffix=".tmp", dir=out.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(doc, fh, indent=indent, allow_nan=False)
            fh.write("\n")
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out
