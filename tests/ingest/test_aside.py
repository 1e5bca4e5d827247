"""A table set aside in a temporary file reads back exactly; tables it could not are refused."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from cobra_twin.ingest.aside import AsideTable, can_set_aside


def test_numeric_and_bool_columns_read_back_bit_for_bit() -> None:
    rng = np.random.default_rng(4)
    df = pd.DataFrame({"t_ns": np.arange(1000, dtype=np.int64) * 1_000_000, "contact_00": rng.random(1000) > 0.5,
                       "fn_00_n": rng.normal(size=1000), "nan": np.full(1000, np.nan), "u8": np.arange(1000) % 7 == 0})
    df["u8"] = df["u8"].astype(np.uint8)
    back = AsideTable(df).take_back()
    assert back.equals(df) and (back.dtypes == df.dtypes).all() and list(back.columns) == list(df.columns)


def test_tables_that_would_not_read_back_exactly_are_refused() -> None:
    assert not can_set_aside(pd.DataFrame({"frame_id": ["a", "b"]}))
    assert not can_set_aside(pd.DataFrame({"x": [1.0, 2.0]}, index=[5, 6]))
    with pytest.raises(ValueError):
        AsideTable(pd.DataFrame({"frame_id": ["a", "b"]}))


def test_a_table_is_taken_back_once() -> None:
    aside = AsideTable(pd.DataFrame({"x": [1.0, 2.0]}))
    aside.take_back()
    with pytest.raises(ValueError):
        aside.take_back()


def test_a_table_dropped_unread_closes_its_file() -> None:
    """A trial dropped with a table still aside (a stage raised) leaves no open file behind."""
    import gc
    import warnings

    aside = AsideTable(pd.DataFrame({"x": [1.0, 2.0]}))
    assert aside._spool is not None
    f = aside._spool._file  # the file only: the spool goes with the table
    with warnings.catch_warnings():
        warnings.simplefilter("error", ResourceWarning)
        del aside
        gc.collect()
    assert f is not None and f.closed


def test_columns_read_from_the_file_are_the_tables_columns_stacked() -> None:
    """:meth:`AsideTable.stacked` gives what ``df[names].to_numpy(dtype)`` gives (values, dtype;
    each column contiguous) while the table stays aside, whole, for a later :meth:`take_back`."""
    rng = np.random.default_rng(5)
    df = pd.DataFrame({"t_ns": np.arange(500, dtype=np.int64), **{f"fn_{k:02d}_n": rng.normal(size=500)
                                                                   for k in range(3)},
                       "contact_00": rng.random(500) > 0.5})
    aside = AsideTable(df)
    for names, dtype in ((["fn_02_n", "fn_00_n"], float), (["contact_00"], bool), (["t_ns"], np.int64)):
        got, want = aside.stacked(names, dtype), df[names].to_numpy(dtype)
        assert got.dtype == want.dtype and got.flags.f_contiguous and np.array_equal(got, want), names
        for rows in ((0, 500), (17, 230), (499, 500), (3, 3)):
            part = aside.stacked(names, dtype, rows)
            assert part.flags.f_contiguous and np.array_equal(part, want[rows[0]:rows[1]]), (names, rows)
    with pytest.raises(KeyError):
        aside.stacked(["nope"], float)
    with pytest.raises(ValueError):
        aside.stacked(["t_ns"], np.int64, (10, 501))
    assert aside.take_back().equals(df)
    with pytest.raises(ValueError):
        aside.stacked(["t_ns"], np.int64)


def _blocks(rng: np.random.Generator, sizes: tuple[int, ...]) -> list[dict[str, np.ndarray]]:
    out, k = [], 0
    for n in sizes:
        out.append({"t_ns": np.arange(k, k + n, dtype=np.int64), "fn_00_n": rng.normal(size=n),
                    "contact_00": rng.random(n) > 0.5, "u8": (np.arange(k, k + n) % 5).astype(np.uint8),
                    "log_t_ns": np.arange(k, k + n, dtype=np.int64) + 7})
        k += n
    return out


def test_a_table_spooled_block_by_block_is_the_whole_table_set_aside() -> None:
    """:class:`AsideSpool`'s table (blocks written as they come, one column's pieces joined as
    it is read back, a row range from the pieces holding it) is ``AsideTable`` of the blocks
    concatenated: the same columns in the order asked for, dtypes and bits, whole and by rows."""
    from cobra_twin.ingest.aside import AsideSpool

    rng = np.random.default_rng(6)
    blocks = _blocks(rng, (7, 1, 300, 64))
    names = ["t_ns", "log_t_ns", "fn_00_n", "contact_00", "u8"]
    whole = pd.DataFrame({k: np.concatenate([b[k] for b in blocks]) for k in names})
    spool = AsideSpool()
    for b in blocks:
        assert spool.append(b)
    assert spool.rows == len(whole) and spool.columns == ("t_ns", "fn_00_n", "contact_00", "u8", "log_t_ns")
    table = spool.finish(names)
    assert table.columns == tuple(names)
    for rows in (None, (0, 372), (5, 9), (7, 8), (8, 308), (371, 372), (9, 9)):  # in and across pieces
        got, want = table.stacked(["fn_00_n", "u8"], float, rows), whole[["fn_00_n", "u8"]].to_numpy(float)
        assert np.array_equal(got, want if rows is None else want[rows[0]:rows[1]])
    back = table.take_back()
    assert back.equals(whole) and (back.dtypes == whole.dtypes).all() and list(back.columns) == names
    with pytest.raises(ValueError):
        spool.finish(names)


def test_a_spool_takes_only_blocks_of_its_first_blocks_columns() -> None:
    from cobra_twin.ingest.aside import AsideSpool

    rng = np.random.default_rng(7)
    first, second = _blocks(rng, (5, 6))
    spool = AsideSpool()
    assert spool.append(first)
    assert not spool.append({**second, "fn_00_n": second["fn_00_n"].astype(np.float32)})  # dtype
    assert not spool.append({k: v for k, v in second.items() if k != "u8"})  # columns
    assert not spool.append({**second, "fn_00_n": np.zeros((6, 2))})  # shape
    assert not spool.append(dict(reversed(second.items())))  # order
    assert not AsideSpool().append({"frame_id": np.array(["a", "b"], dtype=object)})  # objects
    assert spool.rows == 5
    with pytest.raises(ValueError):
        spool.finish(["t_ns"])
    assert spool.finish(list(first)).take_back().equals(pd.DataFrame(first))
