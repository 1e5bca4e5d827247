"""SQL over the catalog: DuckDB views ``trials``, ``cycles`` and ``failures`` on its Parquet files.

The views read the files where they lie (Hive partitions give ``terrain`` and ``gait`` back as
text); a table without rows is still a view, with its columns, so queries never depend on
what a campaign happened to produce.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import pyarrow as pa  # type: ignore[import-untyped]  # pyarrow ships no type stubs

from cobra_twin.campaign.catalog import find_catalog, table_files
from cobra_twin.campaign.schema import PARTITION_COLUMNS, PARTITIONED, TABLES
from cobra_twin.errors import ConfigError

if TYPE_CHECKING:
    import duckdb


class QueryResult(NamedTuple):
    """A query's answer: column names and rows of Python values (NULL as None)."""

    columns: tuple[str, ...]
    rows: list[tuple[Any, ...]]


def _sql_text(s: str) -> str:
    return "'" + s.replace("'", "''") + "'"


def _empty(name: str) -> pa.Table:
    schema = TABLES[name]
    if name in PARTITIONED:
        for c in PARTITION_COLUMNS:
            schema = schema.append(pa.field(c, pa.string()))
    return schema.empty_table()


def _register(con: duckdb.DuckDBPyConnection, root: Path, name: str) -> None:
    files = table_files(root, name)
    if not files:
        con.register(f"_{name}_empty", _empty(name))
        con.execute(f"CREATE VIEW {name} AS SELECT * FROM _{name}_empty")
        return
    listed = "[" + ", ".join(_sql_text(str(f)) for f in files) + "]"
    if name in PARTITIONED:
        types = "{" + ", ".join(f"{_sql_text(c)}: 'VARCHAR'" for c in PARTITION_COLUMNS) + "}"
        source = f"read_parquet({listed}, hive_partitioning = true, hive_types = {types})"
    else:
        source = f"read_parquet({listed})"
    con.execute(f"CREATE VIEW {name} AS SELECT * FROM {source}")


def connect(catalog: str | os.PathLike[str]) -> duckdb.DuckDBPyConnection:
    """An in-memory DuckDB connection with the catalog's tables as views.

    Raises
    ------
    ConfigError
        ``catalog`` holds no complete catalog (neither is one, nor has a ``catalog/`` child).
    """
    import duckdb

    root = find_catalog(catalog)
    if root is None:
        raise ConfigError(f"--catalog {catalog}: no results catalog there (looked for {Path(catalog) / 'catalog'} "
                          f"too); run `cobra-twin campaign DIR --out OUT` and pass --catalog OUT")
    con = duckdb.connect(":memory:")
    for name in TABLES:
        _register(con, root, name)
    return con


def run_query(catalog: str | os.PathLike[str], sql: str) -> QueryResult:
    """Run ``sql`` against the catalog's views.

    Raises
    ------
    ConfigError
        No catalog at ``catalog``, or DuckDB refuses the SQL (its first line of explanation).
    """
    import duckdb

    con = connect(catalog)
    try:
        rel = con.execute(sql)
        columns = tuple(d[0] for d in rel.description) if rel.description else ()
        rows = rel.fetchall() if columns else []
    except duckdb.Error as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ConfigError(f"the query failed: {first} (tables: {', '.join(TABLES)})") from err
    finally:
        con.close()
    return QueryResult(columns, rows)
