"""The catalog's tables, column by column (``cobra-twin/catalog/1``), with their units in the names.

``trials`` and ``cycles`` are partitioned by ``terrain`` and ``gait`` (Hive layout,
``terrain=sand/gait=gait1/part-0.parquet``: the two columns live in the folder names, as
DuckDB, pyarrow and pandas read them back); ``failures`` is one file. Stamps are int64 ns on
the log's clock; ``*_s`` columns are seconds since the trial's ``t0_ns``.
"""

from __future__ import annotations

import pyarrow as pa  # type: ignore[import-untyped]  # pyarrow ships no type stubs

CATALOG_SCHEMA = "cobra-twin/catalog/1"
PARTITION_COLUMNS = ("terrain", "gait")

_KEY_FIELDS = [
    pa.field("trial_id", pa.string(), nullable=False),
    pa.field("source", pa.string()),  # the log's absolute path
    pa.field("format", pa.string()),  # mcap, ros2, ros1, euroc
    pa.field("input_sha256", pa.string()),
    pa.field("options_sha256", pa.string()),
    pa.field("platform_version", pa.string()),
    pa.field("skip_key", pa.string()),
]

#: one row per analysed trial: the headline figures (``pose_source``) and the verdict
TRIALS = pa.schema(_KEY_FIELDS + [
    pa.field("result_dir", pa.string()),  # the trial's result folder, relative to the campaign's --out
    pa.field("t0_ns", pa.int64()),
    pa.field("freq_hz", pa.float64()),  # the gait frequency: the log's own where it says, else detected
    pa.field("freq_detected_hz", pa.float64()),  # from /joint_commands
    pa.field("pose_source", pa.string()),
    pa.field("n_cycles", pa.int64()),
    pa.field("period_s", pa.float64()),
    pa.field("advance_per_cycle_m", pa.float64()),
    pa.field("head_advance_per_cycle_m", pa.float64()),
    pa.field("heading_change_per_cycle_deg", pa.float64()),
    pa.field("speed_mps", pa.float64()),
    pa.field("mean_mech_power_w", pa.float64()),
    pa.field("mean_elec_power_w", pa.float64()),
    pa.field("cot_mech_j_per_kg_m", pa.float64()),
    pa.field("cot_elec_j_per_kg_m", pa.float64()),
    pa.field("duty_factor", pa.float64()),
    pa.field("mass_kg", pa.float64()),
    pa.field("ape_rmse_percent_of_distance", pa.float64()),
    pa.field("contact_state_f1", pa.float64()),
    pa.field("degraded", pa.bool_()),
    pa.field("degraded_reasons", pa.string()),  # "; "-joined
    pa.field("notes", pa.string()),  # "; "-joined
])

#: one row per steady gait cycle and head source of every analysed trial
CYCLES = pa.schema([
    pa.field("trial_id", pa.string(), nullable=False),
    pa.field("pose_source", pa.string()),
    pa.field("cycle", pa.int64()),
    pa.field("t_ns", pa.int64()),
    pa.field("t_end_ns", pa.int64()),
    pa.field("t_s", pa.float64()),
    pa.field("freq_hz", pa.float64()),
    pa.field("com_advance_m", pa.float64()),
    pa.field("head_advance_m", pa.float64()),
    pa.field("head_displacement_m", pa.float64()),
    pa.field("heading_change_deg", pa.float64()),
    pa.field("motion_angle_deg", pa.float64()),
    pa.field("speed_mps", pa.float64()),
    pa.field("mech_energy_j", pa.float64()),
    pa.field("elec_energy_j", pa.float64()),
    pa.field("cot_mech_j_per_kg_m", pa.float64()),
    pa.field("cot_elec_j_per_kg_m", pa.float64()),
    pa.field("duty_factor", pa.float64()),
])

#: one row per trial that could not be analysed, and why
FAILURES = pa.schema(_KEY_FIELDS + [
    pa.field("terrain", pa.string()),  # from the campaign manifest where it lists the trial
    pa.field("gait", pa.string()),
    pa.field("kind", pa.string()),  # the error's class (IngestError, KilledWorker, ...)
    pa.field("reason", pa.string()),
    pa.field("retry", pa.bool_()),  # True: not about the input (a lost worker); the next run tries again
])

TABLES: dict[str, pa.Schema] = {"trials": TRIALS, "cycles": CYCLES, "failures": FAILURES}
PARTITIONED = ("trials", "cycles")
#: each table's row order, so that the same rows give the same bytes
SORT_KEYS: dict[str, tuple[str, ...]] = {"trials": ("trial_id",), "cycles": ("trial_id", "pose_source", "cycle"),
                                         "failures": ("trial_id",)}
