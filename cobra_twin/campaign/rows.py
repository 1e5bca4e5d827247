"""One analysed trial as catalog rows (columns of :mod:`cobra_twin.campaign.schema`).

Rows are plain dicts of Python scalars (NaN as None) so that they travel back from a worker
cheaply and round-trip through Parquet unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict
from typing import Any

from cobra_twin.campaign.schema import CYCLES, TRIALS
from cobra_twin.pipeline import TrialAnalysis, trial_cycles
from cobra_twin.pipeline.output import cycles_table, t0_ns
from cobra_twin.pipeline.results import with_clock

Row = dict[str, Any]
_SUMMARY_COLUMNS = ("n_cycles", "period_s", "advance_per_cycle_m", "head_advance_per_cycle_m",
                    "heading_change_per_cycle_deg", "speed_mps", "mean_mech_power_w", "mean_elec_power_w",
                    "cot_mech_j_per_kg_m", "cot_elec_j_per_kg_m", "duty_factor", "mass_kg")


def scalar(v: Any) -> Any:
    """A plain Python value for a table cell: numpy scalars unwrapped, NaN as None (null)."""
    if hasattr(v, "item"):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def partition_value(v: Any) -> str:
    """A terrain or gait as a Hive folder value (``unknown`` when missing; no path separators)."""
    text = str(v).strip() if v is not None else ""
    for bad in ("/", "\\", "=", "%"):
        text = text.replace(bad, "_")
    return text or "unknown"


def _headline(a: TrialAnalysis) -> Row:
    loc = a.locomotion
    summary = asdict(loc.summary) if loc is not None else {}
    out = {k: scalar(summary.get(k)) for k in _SUMMARY_COLUMNS}
    paired = trial_cycles(a)  # what the sand-vs-rigid comparison pairs trials by
    out["freq_hz"] = scalar(paired.freq_hz if paired is not None else a.freq_hz)
    out["freq_detected_hz"] = scalar(a.freq_hz)
    ev, sc = a.evaluation, a.contact_score
    out["ape_rmse_percent_of_distance"] = scalar(ev.ape_rmse_percent_of_distance) if ev is not None else None
    out["contact_state_f1"] = scalar(sc.state_f1) if sc is not None else None
    return out


def trial_row(a: TrialAnalysis, key: Mapping[str, Any], result_dir: str) -> Row:
    """The ``trials`` row of an analysed trial; ``key`` holds the key columns (``schema._KEY_FIELDS``)."""
    row: Row = {**key, "terrain": partition_value(a.terrain), "gait": partition_value(a.gait),
                "result_dir": result_dir, "t0_ns": t0_ns(a), "pose_source": a.pose_source,
                **_headline(a), "degraded": a.verdict.degraded,
                "degraded_reasons": "; ".join(a.verdict.reasons), "notes": "; ".join(a.notes)}
    return {k: row.get(k) for k in (*TRIALS.names, "terrain", "gait")}


def cycle_rows(a: TrialAnalysis, trial_id: str) -> list[Row]:
    """The ``cycles`` rows of an analysed trial: every head source's steady cycles."""
    table = cycles_table(a)
    t0 = t0_ns(a)
    if table.empty or t0 is None:
        return []
    table = with_clock(table, t0)  # the stamps cycles.parquet carries
    fixed = {"trial_id": trial_id, "freq_hz": scalar(a.freq_hz),
             "terrain": partition_value(a.terrain), "gait": partition_value(a.gait)}
    names = [n for n in CYCLES.names if n not in fixed]
    return [{**fixed, **{n: scalar(v) for n, v in zip(names, values, strict=True)}}
            for values in table[names].itertuples(index=False, name=None)]
