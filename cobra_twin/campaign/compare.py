"""Sand against rigid ground from the catalog alone: the rows are all a campaign's comparison needs."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from cobra_twin.campaign.catalog import CatalogTables
from cobra_twin.campaign.rows import Row
from cobra_twin.locomotion import TerrainComparison, TrialCycles, compare_terrains


def _column(rows: Sequence[Row], name: str) -> NDArray[np.float64]:
    return np.array([np.nan if r[name] is None else r[name] for r in rows], dtype=np.float64)


def catalog_cycles(tables: CatalogTables) -> list[TrialCycles]:
    """Each analysed trial's headline cycles (its ``pose_source``), in trial id order."""
    cycles: dict[str, list[Row]] = {}
    for r in tables.cycles:
        cycles.setdefault(str(r["trial_id"]), []).append(r)
    out = []
    for t in sorted(tables.trials, key=lambda r: str(r["trial_id"])):
        own = sorted((c for c in cycles.get(str(t["trial_id"]), []) if c["pose_source"] == t["pose_source"]),
                     key=lambda c: int(c["cycle"]))
        if not own or t["freq_hz"] is None or t["mass_kg"] is None:
            continue
        out.append(TrialCycles(str(t["trial_id"]), str(t["gait"]), str(t["terrain"]), float(t["freq_hz"]),
                               _column(own, "com_advance_m"), _column(own, "elec_energy_j"),
                               _column(own, "mech_energy_j"), float(t["mass_kg"]), bool(t["degraded"])))
    return out


def catalog_comparisons(tables: CatalogTables, *, seed: int = 0) -> list[TerrainComparison]:
    """Sand against rigid for every gait and frequency the catalog has on both (bootstrap ``seed``)."""
    return compare_terrains(catalog_cycles(tables), seed=seed)
