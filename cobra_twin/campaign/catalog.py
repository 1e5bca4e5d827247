"""The results catalog: the campaign's rows as a Parquet dataset (tables of :mod:`.schema`).

Written by one writer (the campaign's client) as a whole: the new catalog is laid out in a
temporary folder beside the old one and moved into place by
:class:`~cobra_twin.pipeline.ResultWriter` (``.complete`` marker), so a reader or a crash
never sees half of it. The same rows give the same bytes: rows sorted by
:data:`.schema.SORT_KEYS`, fixed writer options, no times of writing anywhere.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa  # type: ignore[import-untyped]  # pyarrow ships no type stubs
import pyarrow.parquet as pq  # type: ignore[import-untyped]

from cobra_twin import __version__
from cobra_twin.campaign.rows import Row
from cobra_twin.campaign.schema import CATALOG_SCHEMA, PARTITION_COLUMNS, PARTITIONED, SORT_KEYS, TABLES
from cobra_twin.pipeline import ResultWriter
from cobra_twin.pipeline.results import COMPLETE_MARKER

CATALOG_NAME = "catalog"
PART_FILE = "part-0.parquet"
#: fixed so that a re-written catalog is byte-identical (pyarrow's version is in ``created_by``)
WRITE_OPTIONS: dict[str, Any] = {"compression": "zstd", "compression_level": 3, "use_dictionary": True,
                                 "write_statistics": True, "version": "2.6", "data_page_version": "1.0"}


@dataclass(frozen=True)
class CatalogTables:
    """The rows of every catalog table (dicts keyed by column; partition columns included)."""

    trials: tuple[Row, ...] = ()
    cycles: tuple[Row, ...] = ()
    failures: tuple[Row, ...] = ()
    notes: tuple[str, ...] = field(default=(), compare=False)

    def table(self, name: str) -> tuple[Row, ...]:
        rows: tuple[Row, ...] = getattr(self, name)
        return rows


def _sorted(name: str, rows: Iterable[Row]) -> list[Row]:
    keys = SORT_KEYS[name]
    return sorted(rows, key=lambda r: tuple(r[k] for k in keys))


def _arrow(name: str, rows: Sequence[Row]) -> pa.Table:
    schema = TABLES[name]
    return pa.Table.from_pylist([{k: r.get(k) for k in schema.names} for r in rows], schema=schema)


def _partitions(rows: Sequence[Row]) -> dict[tuple[str, ...], list[Row]]:
    groups: dict[tuple[str, ...], list[Row]] = {}
    for r in rows:
        groups.setdefault(tuple(str(r[c]) for c in PARTITION_COLUMNS), []).append(r)
    return dict(sorted(groups.items()))


def _write_parquet(path: Path, table: pa.Table) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, path, **WRITE_OPTIONS)


def write_catalog(path: str | os.PathLike[str], tables: CatalogTables, *, source: str) -> Path:
    """Replace the catalog at ``path`` with ``tables``, atomically; returns ``path``.

    Raises
    ------
    ConfigError
        The folder cannot be written.
    """
    out = Path(path)
    counts = {name: len(tables.table(name)) for name in TABLES}
    with ResultWriter(out, verb="campaign", trial_id=CATALOG_NAME, source=source, t0_ns=None) as w:
        for name in TABLES:
            rows = _sorted(name, tables.table(name))
            if name not in PARTITIONED:
                _write_parquet(w.file(name) / PART_FILE, _arrow(name, rows))
                continue
            for values, part in _partitions(rows).items():
                folder = w.file(name).joinpath(*(f"{c}={v}" for c, v in zip(PARTITION_COLUMNS, values, strict=True)))
                _write_parquet(folder / PART_FILE, _arrow(name, part))
        w.json("metrics", {"catalog_schema": CATALOG_SCHEMA, "platform_version": __version__,
                           "partitioning": list(PARTITION_COLUMNS), "rows": counts})
    return out


def _hive_values(file: Path, table_root: Path) -> dict[str, str]:
    parts = file.parent.relative_to(table_root).parts
    return dict(p.split("=", 1) for p in parts if "=" in p)


def table_files(root: Path, name: str) -> list[Path]:
    """The Parquet files of one table of the catalog at ``root``, in a fixed order."""
    return sorted((root / name).rglob("*.parquet")) if (root / name).is_dir() else []


def _read_table(root: Path, name: str) -> tuple[Row, ...]:
    rows: list[Row] = []
    for f in table_files(root, name):
        extra = _hive_values(f, root / name)
        rows.extend({**r, **extra} for r in pq.read_table(f, schema=TABLES[name]).to_pylist())
    return tuple(rows)


def find_catalog(path: str | os.PathLike[str]) -> Path | None:
    """The complete catalog at ``path``: the folder itself, its ``catalog/`` child, or None.

    A catalog whose swap was cut short (the old one moved aside, the new one not yet in
    place) is found under its aside name, ``.catalog.old``.
    """
    p = Path(path)
    for candidate in (p, p / CATALOG_NAME, p / f".{CATALOG_NAME}.old"):
        if (candidate / COMPLETE_MARKER).is_file() and (candidate / "metrics.json").is_file() \
                and any((candidate / name).is_dir() for name in TABLES):
            return candidate
    return None


def read_catalog(path: str | os.PathLike[str]) -> CatalogTables:
    """The rows of the catalog at ``path`` (as :func:`find_catalog` finds it); empty if there is none.

    A catalog of another schema version, or one that cannot be read, is not used (its rows
    are re-made), and a note says so.
    """
    import json

    root = find_catalog(path)
    if root is None:
        return CatalogTables()
    again = "every trial is analysed again"
    try:
        head = json.loads((root / "metrics.json").read_text(encoding="utf-8"))
        if head.get("catalog_schema") != CATALOG_SCHEMA:
            return CatalogTables(notes=(f"{root}: catalog schema {head.get('catalog_schema')!r} is not "
                                        f"{CATALOG_SCHEMA!r}; {again}",))
        return CatalogTables(_read_table(root, "trials"), _read_table(root, "cycles"), _read_table(root, "failures"))
    except (OSError, ValueError, pa.ArrowException) as err:  # ArrowInvalid is a ValueError too
        return CatalogTables(notes=(f"{root}: catalog unreadable ({type(err).__name__}: {err}); {again}",))
