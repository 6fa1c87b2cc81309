"""The one atomic writer of the project's JSON files (GAINS.json, PLAN.json, CERT.json).

The document goes to a temporary file in the same folder and is renamed over the
target (``os.replace`` is atomic on POSIX and Windows), so an interrupted run never
leaves a half-written file under the real name, and a reader sees the old file or the
new one. NaN and infinities are refused: JSON has none, and a bound that is NaN must
never reach a node. A file system that refuses (a directory in the way, no space, no
permission) is a :class:`~quadsafe_ros.errors.QuadsafeError` naming the path, never a traceback.

:func:`create_unique` makes the temporary names (for this writer and for
:mod:`~quadsafe_ros.files.outputs`): created with the permissions of an ordinary new file
(0666 less the umask), not ``tempfile``'s 0600, so the renamed file is readable as if it had
been written in place.
"""

from __future__ import annotations

import json
import os
import secrets
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from quadsafe_ros.errors import QuadsafeError

__all__ = ["create_unique", "write_json_atomic"]


def create_unique(folder: Path, prefix: str, suffix: str, *, directory: bool = False) -> Path:
    """Create a new file (or folder) ``folder/<prefix><random><suffix>`` that did not exist; return its path."""
    for _ in range(100):
        path = folder / f"{prefix}{secrets.token_hex(4)}{suffix}"
        try:
            if directory:
                os.mkdir(path, 0o777)
            else:
                os.close(os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))
        except FileExistsError:
            continue
        return path
    raise QuadsafeError(f"{folder}: cannot create a temporary name {prefix}*{suffix}")  # pragma: no cover


def write_json_atomic(path: str | os.PathLike[str], doc: Mapping[str, Any], indent: int = 2) -> Path:
    """Write ``doc`` as JSON (NaN refused) to a temporary name and rename it over ``path``."""
    out = Path(path)
    # Serialise first: a document that is not JSON (a NaN) must not even create the folder.
    text = json.dumps(doc, indent=indent, allow_nan=False) + "\n"
    tmp: Path | None = None
    try:
        if out.is_dir():
            raise IsADirectoryError(21, "Is a directory")
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = create_unique(out.parent, "." + out.name + ".", ".tmp")
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, out)
    except OSError as exc:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
        raise QuadsafeError(f"{out}: cannot write ({exc.strerror or exc})") from None
    except BaseException:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
        raise
    return out
