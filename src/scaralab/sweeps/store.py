"""A sweep's folder: the manifest, the chunk files (each written atomically), the final table.

Layout::

    DIR/sweep.json                  manifest: format, hash, the sweep file and base scenario as read, chunking
    DIR/chunks/chunk-000000.parquet one file per chunk, written to a temporary name, flushed, then renamed
    DIR/samples.parquet             every row, in sample order (written once all chunks are in)
    DIR/samples.csv                 the same table as CSV, on request
    DIR/summary.json, summary.md, figures/   statistics, worst cases, plots

A chunk file either exists complete or not at all, so after Ctrl-C, a crash or ``kill -9`` a resume runs exactly
the chunks that are missing; rows are pure functions of the sweep file, so the resumed table equals the table of an
uninterrupted sweep.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from .._files import atomic_write_bytes
from ..errors import ScaralabError
from .spec import SweepSpec

__all__ = [
    "SweepFolderError",
    "FORMAT",
    "open_folder",
    "chunk_path",
    "completed_chunks",
    "write_chunk",
    "read_chunks",
    "describe_changes",
    "load_manifest",
]

FORMAT = "scaralab-sweep/1"
MANIFEST = "sweep.json"


class SweepFolderError(ScaralabError, RuntimeError):
    """The output folder cannot take this sweep (holds another sweep, or a changed one on resume)."""


def _flatten(obj: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(obj, dict):
        out: dict[str, Any] = {}
        for k, v in obj.items():
            key = f"{prefix}.{k}" if prefix else str(k)
            if isinstance(k, str) and "." in k:
                key = f'{prefix}."{k}"' if prefix else f'"{k}"'
            out.update(_flatten(v, key))
        return out or {prefix: {}}
    return {prefix: obj}


def describe_changes(old: dict, new: dict, limit: int = 8) -> list[str]:
    """Human-readable differences between two identities (``SweepSpec.identity()``): 'key: old → new'."""
    lines = []
    for part, label in (("sweep", "sweep file"), ("scenario", "base scenario")):
        a, b = _flatten(old.get(part, {})), _flatten(new.get(part, {}))
        for key in sorted(set(a) | set(b)):
            if a.get(key, "<absent>") != b.get(key, "<absent>"):
                lines.append(f"{label}: {key}: {a.get(key, '<absent>')!r} → {b.get(key, '<absent>')!r}")
    fa, fb = old.get("files", {}), new.get("files", {})
    for name in sorted(set(fa) | set(fb)):
        if fa.get(name) != fb.get(name):
            lines.append(f"scenario file: {name}: its content changed (SHA-256 {str(fa.get(name))[:12]}… → "
                         f"{str(fb.get(name))[:12]}…)")  # fmt: skip
    if len(lines) > limit:
        lines = lines[:limit] + [f"… and {len(lines) - limit} more"]
    return lines


def manifest_for(spec: SweepSpec) -> dict:
    return {
        "format": FORMAT,
        "hash": spec.hash,
        "identity": spec.identity(),
        "source": None if spec.source is None else str(spec.source),
        "base_dir": None if spec.base_dir is None else str(spec.base_dir),
        "samples_total": spec.total,
        "chunk_size": spec.chunk_size,
        "chunks": n_chunks(spec),
    }


def n_chunks(spec: SweepSpec) -> int:
    return -(-spec.total // spec.chunk_size)


def load_manifest(folder: Path) -> dict:
    path = Path(folder) / MANIFEST
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SweepFolderError(f"{folder}: no {MANIFEST}: not a sweep folder") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise SweepFolderError(f"{path}: cannot be read: {exc}") from None
    if data.get("format") != FORMAT:
        raise SweepFolderError(f"{path}: format {data.get('format')!r}, this version reads {FORMAT!r}")
    return data


def open_folder(folder: Path, spec: SweepSpec, *, resume: bool) -> None:
    """Prepare ``folder`` for ``spec``: a new sweep needs a folder without a sweep in it; a resume needs the
    same sweep (same hash), else :class:`SweepFolderError` says what changed."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise SweepFolderError(f"--out {folder}: exists and is not a folder")
    manifest = folder / MANIFEST
    if manifest.exists():
        old = load_manifest(folder)
        if not resume:
            raise SweepFolderError(
                f"{folder} already holds a sweep ({old.get('source') or 'unnamed'}): pass --resume to continue it, "
                "or choose another --out folder"
            )
        if old.get("hash") != spec.hash:
            changes = describe_changes(old.get("identity", {}), spec.identity())
            raise SweepFolderError(
                f"{folder}: the sweep changed since it was started, so its finished chunks do not belong to it; "
                "resume refused. Changes:\n  " + "\n  ".join(changes or ["(the content hash differs)"])
            )
        return
    if folder.exists() and any(folder.iterdir()):
        raise SweepFolderError(f"--out {folder}: the folder is not empty and holds no sweep; choose an empty folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(manifest, json.dumps(manifest_for(spec), indent=2, default=str).encode())
    except OSError as exc:
        raise SweepFolderError(f"--out {folder}: cannot write there ({exc.strerror or exc})") from None


def chunk_path(folder: Path, index: int) -> Path:
    return Path(folder) / "chunks" / f"chunk-{index:06d}.parquet"


def chunk_ids(spec: SweepSpec, index: int) -> range:
    lo = index * spec.chunk_size
    return range(lo, min(spec.total, lo + spec.chunk_size))


def completed_chunks(folder: Path, spec: SweepSpec) -> set[int]:
    """Chunks whose files are present and complete (readable, with the expected rows)."""
    import pyarrow.parquet as pq

    done = set()
    for index in range(n_chunks(spec)):
        path = chunk_path(folder, index)
        if not path.exists():
            continue
        try:
            meta = pq.read_metadata(path)
        except Exception:  # a damaged file is simply run again
            continue
        if meta.num_rows == len(chunk_ids(spec, index)):
            done.add(index)
    return done


def write_chunk(folder: Path, index: int, table) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq

    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    return atomic_write_bytes(chunk_path(folder, index), sink.getvalue().to_pybytes())


def read_chunks(folder: Path, spec: SweepSpec):
    """The table of every chunk, in sample order."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from .runner import table_schema

    schema = table_schema(spec)
    tables = [pq.read_table(chunk_path(folder, i), schema=schema) for i in range(n_chunks(spec))]
    return pa.concat_tables(tables) if tables else schema.empty_table()
