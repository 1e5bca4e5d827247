"""Parquet cache of ingested logs, keyed by the log's content hash and the platform version.

One folder per key: ``tables/<n>.parquet`` per topic, ``images/<n>.parquet`` per image
topic (references only, never pixels) and ``index.json`` with the rest. A cache entry
that fails to load is ignored (and rebuilt), never trusted half-way.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from cobra_twin import __version__
from cobra_twin.ingest.calibration import Calibration
from cobra_twin.ingest.ingest import ImageStream, Ingested
from cobra_twin.ingest.readers.base import Loss
from cobra_twin.ingest.validate import StreamStats

CACHE_FORMAT = 2
_BLOCK = 1 << 22


def content_hash(path: Path) -> str:
    """SHA-1 over the bytes of a file, or of every file of a folder (relative names too)."""
    h = hashlib.sha1(usedforsecurity=False)
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    for f in files:
        if path.is_dir():
            h.update(str(f.relative_to(path)).encode())
        with open(f, "rb") as fh:
            while block := fh.read(_BLOCK):
                h.update(block)
    return h.hexdigest()


def _stat_fingerprint(path: Path) -> list[list[Any]]:
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    out = []
    for f in files:
        st = f.stat()
        out.append([str(f.resolve()), st.st_size, st.st_mtime_ns, st.st_ino])
    return out


def memo_content_hash(path: Path, cache_dir: Path | None) -> str:
    """:func:`content_hash`, remembered per (path, size, mtime_ns, inode) in ``cache_dir``.

    Like git's index: re-hashing a 200 MB log on every open would cost more than reading
    the cached tables, so the hash is recomputed only when the file's stat changes.
    """
    if cache_dir is None:
        return content_hash(path)
    fp = _stat_fingerprint(path)
    name = hashlib.sha1(str(path.resolve()).encode(), usedforsecurity=False).hexdigest()
    memo = cache_dir / "stat-index" / f"{name}.json"
    try:
        entry = json.loads(memo.read_text())
        if entry.get("stat") == fp:
            return str(entry["hash"])
    except (OSError, ValueError, KeyError, TypeError):
        pass
    digest = content_hash(path)
    try:
        memo.parent.mkdir(parents=True, exist_ok=True)
        tmp = memo.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps({"stat": fp, "hash": digest}))
        os.replace(tmp, memo)
    except OSError:
        pass  # a read-only cache still works, only slower
    return digest


def cache_key(path: Path, hints: Mapping[str, str], cache_dir: Path | None = None) -> str:
    """Key of a log: content hash, platform version, cache format, topic type hints."""
    extra = json.dumps(sorted(hints.items())).encode()
    tag = hashlib.sha1(extra + f"{__version__}/{CACHE_FORMAT}".encode(), usedforsecurity=False)
    return f"{memo_content_hash(path, cache_dir)}-{tag.hexdigest()[:12]}"


def _calib_to(c: Calibration | None) -> dict[str, Any] | None:
    if c is None:
        return None
    out: dict[str, Any] = {}
    for k, v in c.__dict__.items():
        out[k] = v.tolist() if isinstance(v, np.ndarray) else v
    return out


def _calib_from(d: dict[str, Any] | None) -> Calibration | None:
    if d is None:
        return None
    arr: dict[str, Any] = {k: (np.asarray(v, dtype=np.float64) if isinstance(v, list) else v) for k, v in d.items()}
    return Calibration(**arr)


def save(cache_dir: Path, key: str, ing: Ingested) -> Path:
    """Write ``ing`` under ``cache_dir/key`` atomically (temp folder, then rename)."""
    cache_dir.mkdir(parents=True, exist_ok=True)
    final = cache_dir / key
    tmp = Path(tempfile.mkdtemp(prefix=f".{key[:8]}-", dir=cache_dir))
    (tmp / "tables").mkdir()
    (tmp / "images").mkdir()
    tables = {}
    for n, (topic, df) in enumerate(ing.tables.items()):
        df.to_parquet(tmp / "tables" / f"{n}.parquet", index=False)
        tables[topic] = n
    images = {}
    for n, (topic, im) in enumerate(ing.images.items()):
        im.refs.to_parquet(tmp / "images" / f"{n}.parquet", index=False)
        images[topic] = [n, im.msgtype, im.encoding]
    index = {
        "source": ing.source, "format": ing.format, "metadata": ing.metadata,
        "topic_types": ing.topic_types, "tables": tables, "images": images,
        "stats": {k: v.to_dict() for k, v in ing.stats.items()},
        "losses": [list(x) for x in ing.losses], "notes": ing.notes,
        "calibration": _calib_to(ing.calibration),
    }
    (tmp / "index.json").write_text(json.dumps(index))
    if final.exists():
        shutil.rmtree(final, ignore_errors=True)
    try:
        os.replace(tmp, final)
    except OSError:  # a concurrent writer won the race; its entry is as good
        shutil.rmtree(tmp, ignore_errors=True)
    return final


def load(cache_dir: Path, key: str, skip: frozenset[str] = frozenset()) -> Ingested | None:
    """The cached entry for ``key``, or None when absent or unreadable; the tables of the
    topics in ``skip`` are not read (the entry has none for them)."""
    root = cache_dir / key
    try:
        index = json.loads((root / "index.json").read_text())
        tables = {t: pd.read_parquet(root / "tables" / f"{n}.parquet")
                  for t, n in index["tables"].items() if t not in skip}
        images = {t: ImageStream(m, e, pd.read_parquet(root / "images" / f"{n}.parquet"))
                  for t, (n, m, e) in index["images"].items()}
        stats = {}
        for k, v in index["stats"].items():
            v["gaps"] = tuple(tuple(g) for g in v["gaps"])
            stats[k] = StreamStats(**v)
        return Ingested(
            index["source"], index["format"], index["metadata"], index["topic_types"], tables,
            images, stats, [Loss(*x) for x in index["losses"]], index["notes"],
            _calib_from(index["calibration"]),
        )
    except (OSError, ValueError, KeyError, TypeError):
        return None
