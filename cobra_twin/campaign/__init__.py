"""Campaigns: every trial of a field campaign analysed on Dask (``engine``), and the results
catalog they fill, a Parquet dataset partitioned by terrain and gait (``catalog``, ``schema``),
read with SQL through DuckDB (``query``)."""

from __future__ import annotations

from cobra_twin.campaign.catalog import CatalogTables, find_catalog, read_catalog, write_catalog
from cobra_twin.campaign.engine import CampaignOptions, CampaignResult, run_campaign
from cobra_twin.campaign.task import TrialOutcome, TrialTask, run_trial

__all__ = ["CampaignOptions", "CampaignResult", "CatalogTables", "TrialOutcome", "TrialTask", "find_catalog",
           "read_catalog", "run_campaign", "run_trial", "write_catalog"]
