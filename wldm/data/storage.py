"""On-disk plumbing of datasets: atomic directories, file manifests and integrity checks."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import uuid
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from wldm.atomic import write_json_atomic

META_FILE = "meta.json"
FORMAT_VERSION = 2  # 2: meta.json carries its own digest (meta_sha256)


class DatasetIntegrityError(RuntimeError):
    """A dataset on disk is incomplete, truncated or was modified after it was written."""


def file_sha256(path: Path, chunk: int = 1 << 22) -> str:
    """The SHA-256 hex digest of the file at ``path``."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def file_manifest(root: Path, exclude: tuple[str, ...] = (META_FILE,)) -> dict[str, dict]:
    """``{relative path: {"size", "sha256"}}`` of every file under ``root`` but ``exclude``."""
    manifest = {}
    for path in sorted(p for p in root.rglob("*") if p.is_file()):
        rel = path.relative_to(root).as_posix()
        if rel in exclude:
            continue
        manifest[rel] = {"size": path.stat().st_size, "sha256": file_sha256(path)}
    return manifest


def content_hash(obj: dict) -> str:
    """The SHA-256 of ``obj`` as key-sorted JSON: of a manifest (paths, sizes and file hashes), a meta, a config."""
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()


class DatasetHashMismatch(ValueError):
    """A dataset's hash is not the one expected (other demonstrations, or another collection's)."""


def check_expected_hash(actual: str, expected: str | None, path: str | Path = "the dataset") -> None:
    """Refuse ``actual`` unless it starts with ``expected`` (8 or more hex digits; ``None``: no check).

    A matching hash shows the files are those the hash was published for; it proves nothing about who
    made them, since anyone can recompute a manifest's hash (docs/security.md)."""
    if expected is None:
        return
    expected = str(expected).strip().lower()
    if len(expected) < 8 or any(c not in "0123456789abcdef" for c in expected):
        raise ValueError(f"--expect {expected!r}: expected a dataset hash of 8 or more hex digits")
    if not actual.startswith(expected):
        raise DatasetHashMismatch(f"{path}: hash {actual[:16]}..., expected {expected[:16]}...: not the dataset "
                                  f"the results were made on")


def meta_digest(meta: dict) -> str:
    """The SHA-256 of a dataset's ``meta.json`` content, its own ``meta_sha256`` field left out."""
    return content_hash({k: v for k, v in meta.items() if k != "meta_sha256"})


def write_meta(root: Path, meta: dict) -> None:
    """Write ``root/meta.json`` atomically, with its digest (:func:`meta_digest`) as ``meta_sha256``."""
    write_json_atomic(Path(root) / META_FILE, meta | {"meta_sha256": meta_digest(meta)})


def verify_manifest(root: Path, manifest: dict[str, dict], check_hashes: bool = True) -> None:
    """Raise :class:`DatasetIntegrityError` naming the first file that is missing, truncated or changed."""
    for rel, entry in manifest.items():
        path = root / rel
        if not path.is_file():
            raise DatasetIntegrityError(f"{root}: file {rel} is missing")
        size = path.stat().st_size
        if size != entry["size"]:
            raise DatasetIntegrityError(
                f"{root}: file {rel} has {size} bytes, expected {entry['size']} (truncated or replaced)"
            )
        if check_hashes and file_sha256(path) != entry["sha256"]:
            raise DatasetIntegrityError(f"{root}: file {rel} was modified after the dataset was written")
    extra = sorted(
        p.relative_to(root).as_posix()
        for p in root.rglob("*")
        if p.is_file() and p.relative_to(root).as_posix() not in manifest and p.name != META_FILE
    )
    if extra:
        raise DatasetIntegrityError(f"{root}: unexpected files {extra[:3]} not in the manifest")


def read_meta(root: Path) -> dict:
    """The dataset's ``meta.json``; a clear error if it is absent or unreadable."""
    path = Path(root) / META_FILE
    if not path.is_file():
        raise DatasetIntegrityError(
            f"{root} is not a complete wldm dataset (no {META_FILE}; an interrupted collection?)"
        )
    try:
        meta = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise DatasetIntegrityError(f"{path} is not valid JSON: {e}") from None
    if meta.get("format_version") != FORMAT_VERSION:
        raise DatasetIntegrityError(
            f"{root}: dataset format {meta.get('format_version')!r}, this wldm reads {FORMAT_VERSION} "
            f"(collect it again with this wldm)"
        )
    if meta.get("meta_sha256") != meta_digest(meta):
        raise DatasetIntegrityError(
            f"{path} was edited after the dataset was written (its content no longer matches its meta_sha256)"
        )
    if "manifest" in meta and meta.get("hash") != content_hash(meta["manifest"]):
        raise DatasetIntegrityError(f"{path}: its hash {meta.get('hash')!r} is not the hash of its manifest")
    return meta


@contextmanager
def atomic_directory(final: Path, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary sibling directory that becomes ``final`` only if the block succeeds.

    An exception (or a kill) leaves ``final`` untouched; the temporary directory is
    removed on exceptions (a kill leaves a hidden ``.<name>.tmp-*`` behind, never a
    directory that looks complete).
    """
    final = Path(final)
    if final.exists() and not overwrite:
        raise FileExistsError(f"{final} exists; pass overwrite=True (--overwrite) to replace it")
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.parent / f".{final.name}.tmp-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if final.exists():
        old = final.parent / f".{final.name}.old-{uuid.uuid4().hex[:8]}"
        os.replace(final, old)
    os.replace(tmp, final)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
