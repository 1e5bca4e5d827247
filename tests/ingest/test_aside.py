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
    f = aside._file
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
