"""Analyse every trial of a campaign on Dask, and write the results catalog (the client's side).

The plan: every trial :func:`~cobra_twin.ingest.find_trials` finds becomes one task
(:func:`~cobra_twin.campaign.task.run_trial`), given the skip key of its result in the
previous catalog. The client collects outcomes as they finish, reports progress, and, as
the one writer, replaces the catalog (every ``CHECKPOINT_S`` while it runs, on Ctrl-C, and
at the end): the rows of trials analysed now, the previous rows of trials skipped (or not
yet finished), a ``failures`` row for each trial that failed.

A worker that dies takes its running task with it; the scheduler runs the task again on
another worker (up to ``distributed.scheduler.allowed-failures`` times, then ``KilledWorker``,
which is recorded as a failure to retry on the next run).
"""

from __future__ import annotations

import os
import shutil
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cobra_twin.campaign.catalog import CATALOG_NAME, CatalogTables, read_catalog, write_catalog
from cobra_twin.campaign.cluster import campaign_client, check_workers
from cobra_twin.campaign.digest import options_digest
from cobra_twin.campaign.progress import CampaignProgress
from cobra_twin.campaign.rows import Row
from cobra_twin.campaign.task import FAILED, OK, SKIPPED, TrialOutcome, TrialTask, failure_row, key_columns, run_trial
from cobra_twin.ingest import find_trials
from cobra_twin.ingest.discover import TrialRef
from cobra_twin.pipeline import AnalysisConfig
from cobra_twin.pipeline.results import COMPLETE_MARKER

if TYPE_CHECKING:
    from distributed import Client

RESULTS_NAME = "results"
#: how often the catalog is written while a campaign runs, s
CHECKPOINT_S = 30.0


@dataclass(frozen=True)
class CampaignOptions:
    """How each trial is analysed, and whether current results are re-made (``force``)."""

    config: AnalysisConfig = AnalysisConfig()
    topic_map: Path | None = None
    cache_dir: Path | None = None
    force: bool = False


@dataclass(frozen=True)
class CampaignResult:
    """A finished campaign: one outcome per trial (plan order), where things are, what it cost.

    ``wall_s``: the whole call (discovery, cluster start, tasks, catalog); ``tasks_s``: from
    the first task submitted to the last outcome in, the part that scales with workers.
    """

    out: Path
    catalog: Path
    outcomes: tuple[TrialOutcome, ...]
    tables: CatalogTables
    dashboard: str | None
    n_workers: int
    wall_s: float
    tasks_s: float

    def count(self, status: str) -> int:
        return sum(o.status == status for o in self.outcomes)

    @property
    def failed(self) -> list[TrialOutcome]:
        return [o for o in self.outcomes if o.status == FAILED]


def _previous_key(ref: TrialRef, previous: Mapping[str, Row], out: Path) -> str | None:
    """The skip key of a trial's current result: a complete result folder, or a failure about its input."""
    row = previous.get(ref.trial_id)
    if row is None:
        return None
    if "result_dir" in row:
        complete = (out / str(row["result_dir"]) / COMPLETE_MARKER).is_file()
        return str(row["skip_key"]) if complete else None
    return None if row["retry"] or row["skip_key"] is None else str(row["skip_key"])


def _absolute(path: Path | None) -> str | None:
    """A path as a worker elsewhere sees it (its working folder is not ours)."""
    return None if path is None else str(Path(path).resolve())


def plan(refs: Sequence[TrialRef], out: Path, options: CampaignOptions, previous: CatalogTables) -> list[TrialTask]:
    """One task per trial; ``previous`` (the catalog's rows) decides which may be skipped."""
    opt_sha = options_digest(options.config, options.topic_map)
    known: dict[str, Row] = {r["trial_id"]: r for r in (*previous.failures, *previous.trials)}
    return [TrialTask(ref.trial_id, str(ref.path), ref.format, str(out), f"{RESULTS_NAME}/{ref.trial_id}",
                      options.config, opt_sha, None if options.force else _previous_key(ref, known, out),
                      _absolute(options.topic_map), _absolute(options.cache_dir), dict(ref.metadata))
            for ref in refs]


def _size(path: str) -> int:
    p = Path(path)
    try:
        return p.stat().st_size if p.is_file() else sum(f.stat().st_size for f in p.rglob("*") if f.is_file())
    except OSError:
        return 0


def _lost(task: TrialTask, err: BaseException) -> TrialOutcome:
    """The outcome of a task that raised instead of returning (its worker died too often, the
    cluster went away): nothing is known of the input, so the next run tries again."""
    reason = " ".join(str(err).split()) or type(err).__name__
    return TrialOutcome(task.trial_id, FAILED, key_columns(task, None), kind=type(err).__name__, reason=reason,
                        retry=True)


Checkpoint = Callable[[Mapping[str, TrialOutcome]], object]


def execute(client: Client, tasks: Sequence[TrialTask], progress: CampaignProgress,
            checkpoint: Checkpoint | None = None, every_s: float = CHECKPOINT_S) -> dict[str, TrialOutcome]:
    """Run ``tasks`` on ``client``'s cluster, biggest logs first; outcomes by trial id.

    ``checkpoint`` gets the outcomes so far every ``every_s`` and when the run is interrupted
    (Ctrl-C), so that a campaign cut short resumes where it was.
    """
    from distributed import as_completed

    futures = {client.submit(run_trial, t, key=f"cobra-trial-{t.trial_id}-{os.urandom(4).hex()}",
                             priority=_size(t.path), pure=False): t for t in tasks}
    outcomes: dict[str, TrialOutcome] = {}
    last = time.monotonic()
    try:
        for future in as_completed(futures):  # type: ignore[no-untyped-call]
            task = futures[future]
            try:
                outcome = future.result()
            except Exception as err:  # noqa: BLE001 - one lost trial (KilledWorker, a bug) must not end the campaign
                outcome = _lost(task, err)
            outcomes[task.trial_id] = outcome
            future.release()
            progress.update(outcome)
            if checkpoint is not None and time.monotonic() - last >= every_s:
                checkpoint(outcomes)
                last = time.monotonic()
    except KeyboardInterrupt:
        if checkpoint is not None:
            checkpoint(outcomes)
        raise
    return outcomes


def _by_trial(rows: Sequence[Row]) -> dict[str, list[Row]]:
    out: dict[str, list[Row]] = {}
    for r in rows:
        out.setdefault(str(r["trial_id"]), []).append(r)
    return out


def _rows(tasks: Sequence[TrialTask], outcomes: Mapping[str, TrialOutcome], previous: CatalogTables) -> CatalogTables:
    """The new catalog: fresh rows for trials run now, the previous rows of those skipped or not
    yet finished (a checkpoint loses nothing the previous catalog held)."""
    trials, cycles, failures = [], [], []
    old = {name: _by_trial(previous.table(name)) for name in ("trials", "cycles", "failures")}
    for t in tasks:
        o = outcomes.get(t.trial_id)
        if o is None or o.status == SKIPPED:
            trials += old["trials"].get(t.trial_id, [])
            cycles += old["cycles"].get(t.trial_id, [])
            failures += old["failures"].get(t.trial_id, [])
        elif o.status == OK and o.trial is not None:
            trials.append(o.trial)
            cycles += o.cycles
        else:
            failures.append(failure_row(o.key, t.metadata, o.kind, o.reason, retry=o.retry))
    return CatalogTables(tuple(trials), tuple(cycles), tuple(failures))


def _remove_leftovers(results: Path) -> None:
    """Temporary result folders of attempts that died with their worker (``ResultWriter`` names)."""
    if results.is_dir():
        for p in results.glob(".*.part"):
            shutil.rmtree(p, ignore_errors=True)


def _dashboard(client: Client) -> str | None:
    try:
        link: Any = client.dashboard_link
    except (KeyError, AttributeError):
        return None
    return str(link) if link else None


def _dashboard_note(link: str | None) -> str:
    """The dashboard's address, and where to look when bokeh (its live plots) is not installed."""
    import importlib.util

    if link is None:
        return "dashboard none"
    if importlib.util.find_spec("bokeh") is None:
        pages = link.rsplit("/", 1)[0] + "/info/main/workers.html"
        return f"dashboard {link} (its plots need bokeh, not installed here; without it: {pages})"
    return f"dashboard {link}"


def run_campaign(paths: Sequence[str | os.PathLike[str]], out: str | os.PathLike[str],
                 options: CampaignOptions | None = None, *, scheduler: str | None = None,
                 n_workers: int | None = None, progress: CampaignProgress | None = None) -> CampaignResult:
    """Analyse every trial under ``paths`` into ``out/results/<trial_id>/`` and write ``out/catalog/``.

    ``scheduler``: a Dask scheduler's address (``tcp://host:port``); else a ``LocalCluster``
    of ``n_workers`` processes. A trial that fails is recorded in the catalog's ``failures``.

    Raises
    ------
    IngestError
        Nothing to analyse under ``paths``, or a manifest there is broken.
    ConfigError
        The cluster cannot be reached or runs another cobra-twin; ``out`` cannot be written.
    """
    opts = options or CampaignOptions()
    root = Path(out).resolve()  # the workers' working folders are not ours
    t0 = time.perf_counter()
    refs = find_trials(list(paths))
    previous = read_catalog(root / CATALOG_NAME)
    tasks = plan(refs, root, opts, previous)
    prog = progress or CampaignProgress(len(tasks))
    for note in previous.notes:
        prog.say(f"campaign: {note}")
    with campaign_client(scheduler, n_workers, len(tasks)) as client:
        n = check_workers(client)
        dashboard = _dashboard(client)
        prog.say(f"campaign: {len(tasks)} trial(s) on {n} worker(s) at {client.scheduler_info()['address']}; "
                 f"{_dashboard_note(dashboard)}")
        source = str(Path(paths[0]).resolve())

        def checkpoint(done: Mapping[str, TrialOutcome]) -> Path:
            return write_catalog(root / CATALOG_NAME, _rows(tasks, done, previous), source=source)

        t_tasks = time.perf_counter()
        outcomes = execute(client, tasks, prog, checkpoint)
        tasks_s = time.perf_counter() - t_tasks
    prog.close()
    tables = _rows(tasks, outcomes, previous)
    catalog = write_catalog(root / CATALOG_NAME, tables, source=source)
    _remove_leftovers(root / RESULTS_NAME)
    return CampaignResult(root, catalog, tuple(outcomes[t.trial_id] for t in tasks), tables, dashboard, n,
                          time.perf_counter() - t0, tasks_s)
