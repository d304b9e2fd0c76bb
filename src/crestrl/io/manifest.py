"""Manifests: the sha256 of every file of a directory, written last, checked before reading.

A directory whose ``manifest.json`` verifies holds exactly the bytes its writer wrote: a file
that was truncated, emptied, removed, replaced or had a single byte flipped is found and named
before anything reads it. The manifest is written after every file it lists, so a directory
that a kill left half written has none and is never taken for complete.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from crestrl.errors import CrestrlError
from crestrl.io import atomic
from crestrl.io.paths import UnsafePathError, inside

__all__ = ["MANIFEST", "ManifestError", "file_sha256", "verify_manifest", "write_manifest"]

#: File name of a checkpoint's manifest, written last.
MANIFEST = "manifest.json"


class ManifestError(CrestrlError):
    """A directory does not match its manifest (or has none); the message names the file."""


def file_sha256(path: Path) -> str:
    """The hex sha256 of a file's bytes."""
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def write_manifest(directory: Path, *, kind: str, version: int, **meta: Any) -> dict[str, Any]:
    """List every regular file of ``directory`` with its size and sha256 in ``manifest.json``.

    Hidden files (an atomic write's temporaries) are left out. The sums are computed from the
    files as they are on disk, after they were written.
    """
    files = {}
    for path in sorted(directory.iterdir()):
        if path.name == MANIFEST or path.name.startswith(".") or not path.is_file():
            continue
        files[path.name] = {"bytes": path.stat().st_size, "sha256": file_sha256(path)}
    manifest = {"kind": kind, "format": version, **meta, "files": files}
    atomic.write_json(directory / MANIFEST, manifest, inside=directory)
    atomic.fsync_dir(directory)
    return manifest


def verify_manifest(
    directory: Path, *, kind: str, version: int, required: Iterable[str] = ()
) -> dict[str, Any]:
    """The manifest of ``directory`` once every file it lists matches it; raises otherwise.

    Raises :class:`ManifestError` naming the first problem: the directory or its manifest
    missing or unreadable, another kind or format version, a ``required`` file not listed, a
    listed file missing, of another size or with another sha256.
    """
    path = directory / MANIFEST
    if not directory.is_dir():
        raise ManifestError(f"{directory} does not exist")
    if not path.is_file():
        raise ManifestError(f"{path} is missing (the directory was not completely written)")
    try:
        manifest = json.loads(path.read_bytes())
    except (OSError, ValueError) as exc:  # ValueError: bad JSON or bad UTF-8
        raise ManifestError(f"{path} is not readable ({' '.join(str(exc).split())})") from None
    if not isinstance(manifest, dict) or not isinstance(manifest.get("files"), dict):
        raise ManifestError(f"{path} is not a crestrl manifest")
    if manifest.get("kind") != kind or manifest.get("format") != version:
        raise ManifestError(
            f"{path} describes a {manifest.get('kind')!r} of format {manifest.get('format')!r}; "
            f"this crestrl reads {kind!r} format {version}"
        )
    files: dict[str, Any] = manifest["files"]
    for name in required:
        if name not in files:
            raise ManifestError(f"{path} does not list {name}")
    for name, entry in files.items():
        # A plain file name (the fixed pattern of crestrl.io.paths), resolving inside directory.
        try:
            file = inside(directory, name, what=f"{path}: file")
        except UnsafePathError as exc:
            raise ManifestError(str(exc)) from None
        if os.path.basename(name) != name:
            raise ManifestError(f"{path} lists {name!r}, which is not a file of {directory}")
        if not isinstance(entry, dict):
            raise ManifestError(f"{path}: the entry of {name} is not an object")
        if not file.is_file():
            raise ManifestError(f"{file} is missing")
        size = file.stat().st_size
        if size != entry.get("bytes"):
            raise ManifestError(
                f"{file} has {size} bytes, its manifest says {entry.get('bytes')} "
                "(truncated or replaced)"
            )
        if file_sha256(file) != entry.get("sha256"):
            raise ManifestError(f"{file} is damaged (its sha256 differs from the manifest's)")
    return manifest
