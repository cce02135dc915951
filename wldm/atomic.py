"""Atomic file writes: a file is either its old self or wholly the new one, never half-written."""

from __future__ import annotations

import json
import os
import uuid
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary sibling of ``path`` to write to; it replaces ``path`` (one rename) only if the block
    succeeds, and is removed if it raises. The temporary name keeps ``path``'s suffix, for writers that
    pick their format by it."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp-{uuid.uuid4().hex[:8]}{path.suffix}")
    try:
        yield tmp
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, path)


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (:func:`atomic_path`)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_json_atomic(path: str | Path, obj: dict) -> None:
    """Write ``obj`` as indented, key-sorted JSON to ``path`` atomically (:func:`atomic_path`)."""
    write_text_atomic(path, json.dumps(obj, indent=2, sort_keys=True))
