"""What a log holds and what is wrong with it: per-stream statistics and losses.

Per stream (from the per-message stamps, in log order): count, rate (1 / median
period), gaps longer than three periods, out-of-order and duplicate header stamps,
rows with NaN/inf, clock jumps (a step of more than max(1 s, 10 periods) in the offset
between header stamp and log time), and decode failures.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from cobra_twin.ingest.decode import NAN_MEANS_UNKNOWN
from cobra_twin.ingest.readers.base import Loss

GAP_PERIODS = 3.0
_MAX_LISTED = 5


@dataclass(frozen=True)
class StreamStats:
    """Statistics of one topic; times int64 ns, gaps as (t_start_ns, t_end_ns) pairs.

    ``rate_hz`` is 1 / median period of the header stamps (robust to gaps and bursts);
    ``mean_rate_hz`` is the average over the stream's span.
    """

    topic: str
    msgtype: str
    count: int
    rate_hz: float
    duration_s: float
    n_gaps: int
    gaps: tuple[tuple[int, int], ...]
    out_of_order: int
    duplicates: int
    non_finite: int
    clock_jumps: int
    decode_failures: int
    t_first_ns: int | None = None  # log time of the first / last readable message
    t_last_ns: int | None = None
    mean_rate_hz: float = 0.0  # (count - 1) / duration; rate_hz is 1 / median period

    def to_dict(self) -> dict[str, Any]:
        d = dict(self.__dict__)
        d["gaps"] = [list(g) for g in self.gaps]
        return d


@dataclass(frozen=True)
class ValidationReport:
    """Everything ingest found wrong or noteworthy in one log."""

    streams: Mapping[str, StreamStats]
    losses: tuple[Loss, ...]
    missing_roles: tuple[str, ...]
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def ok(self) -> bool:
        """True when nothing was lost and no stream shows a defect."""
        return not self.losses and not any(
            s.n_gaps or s.out_of_order or s.duplicates or s.non_finite or s.clock_jumps
            or s.decode_failures for s in self.streams.values()
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "ok": self.ok,
            "streams": {k: v.to_dict() for k, v in self.streams.items()},
            "losses": [l._asdict() for l in self.losses],
            "missing_roles": list(self.missing_roles),
            "notes": list(self.notes),
        }


def stream_stats(
    topic: str,
    msgtype: str,
    t_ns: npt.NDArray[np.int64],
    log_t_ns: npt.NDArray[np.int64],
    table: pd.DataFrame | None,
    decode_failures: int,
    non_finite: int | None = None,
) -> StreamStats:
    """Statistics of one stream from its per-message stamps (log order) and table;
    ``non_finite``: its rows with a NaN or inf, counted already (the table is then not read
    for them: a topic ingest reduced block by block has none)."""
    n = int(len(t_ns))
    gaps: tuple[tuple[int, int], ...]
    rate, dur, gaps, n_gaps, ooo, dup, jumps = 0.0, 0.0, (), 0, 0, 0, 0
    if n >= 2:
        order = np.argsort(t_ns, kind="stable")
        ts = t_ns[order]
        dt = np.diff(ts)
        pos = dt[dt > 0]
        period = float(np.median(pos)) if len(pos) else 0.0
        rate = 1e9 / period if period > 0 else 0.0
        dur = float(ts[-1] - ts[0]) / 1e9
        if period > 0:
            idx = np.flatnonzero(dt > GAP_PERIODS * period)
            n_gaps = int(len(idx))
            gaps = tuple((int(ts[i]), int(ts[i + 1])) for i in idx[:_MAX_LISTED])
        ooo = int(np.count_nonzero(np.diff(t_ns) < 0))
        dup = int(n - len(np.unique(t_ns)))
        off = (t_ns - log_t_ns).astype(np.float64)
        jump_lim = max(1e9, 10 * period)
        jumps = int(np.count_nonzero(np.abs(np.diff(off)) > jump_lim))
    nonfin = 0 if non_finite is None else non_finite
    if non_finite is None and table is not None and len(table):
        num = table.select_dtypes(include=[np.floating])
        nonfin = non_finite_rows({str(c): num[c].to_numpy() for c in num.columns}, msgtype)
    t0 = int(log_t_ns.min()) if n else None
    t1 = int(log_t_ns.max()) if n else None
    mean_rate = (n - 1) / dur if dur > 0 else 0.0
    return StreamStats(topic, msgtype, n, rate, dur, n_gaps, gaps, ooo, dup, nonfin, jumps,
                       decode_failures, t0, t1, mean_rate)


def non_finite_rows(columns: Mapping[str, Any], msgtype: str) -> int:
    """Rows with a NaN or inf in any floating column of ``columns`` (name -> (n,) array, all of
    one length), the columns whose message definition lets NaN mean "not measured" left out
    (:data:`~cobra_twin.ingest.decode.NAN_MEANS_UNKNOWN`)."""
    unknown = NAN_MEANS_UNKNOWN.get(msgtype, frozenset())
    bad: npt.NDArray[np.bool_] | None = None
    for name, col in columns.items():
        values = np.asarray(col)
        if values.dtype.kind != "f" or name in unknown:
            continue
        flags = ~np.isfinite(values)
        bad = flags if bad is None else bad | flags
    return 0 if bad is None else int(np.count_nonzero(bad))


def build_report(
    streams: Mapping[str, StreamStats],
    losses: Sequence[Loss],
    roles: Mapping[str, str],
    wanted_roles: Sequence[str],
    notes: Sequence[str],
) -> ValidationReport:
    """Assemble the report; ``wanted_roles`` are the roles that have no readable topic."""
    missing = tuple(r for r in wanted_roles if r not in roles)
    return ValidationReport(dict(streams), tuple(losses), missing, tuple(notes))


def report_rows(report: ValidationReport) -> list[list[str]]:
    """The report as text rows for a table (one per stream), header first."""
    head = ["topic", "type", "count", "rate_hz", "dur_s", "gaps", "ooo", "dup", "nan", "jumps",
            "failed"]
    rows = [head]
    for s in report.streams.values():
        rows.append([s.topic, s.msgtype.split("/")[-1], str(s.count), f"{s.rate_hz:.1f}",
                     f"{s.duration_s:.1f}", str(s.n_gaps), str(s.out_of_order),
                     str(s.duplicates), str(s.non_finite), str(s.clock_jumps),
                     str(s.decode_failures)])
    return rows
