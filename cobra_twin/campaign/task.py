"""One campaign task, as a worker runs it: one trial's path in, its outcome and catalog rows out.

Only paths and options travel to the worker; it reads the log itself (ingest streams it),
writes the trial's result folder and its report through :func:`~cobra_twin.pipeline.job.analyze_into`
(as ``analyze`` does; no rerun recording, which ``cobra-twin view RESULT`` writes on demand), and
sends back rows, a few hundred bytes per cycle. An error about the input is an outcome, not
an exception: the other trials go on, and the catalog records why.
"""

from __future__ import annotations

import logging
import os
import resource
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

from cobra_twin import __version__
from cobra_twin.campaign.digest import input_digest, skip_key
from cobra_twin.campaign.rows import Row, cycle_rows, partition_value, trial_row
from cobra_twin.errors import CobraTwinError
from cobra_twin.pipeline import AnalysisConfig
from cobra_twin.pipeline.job import analyze_into

OK, SKIPPED, FAILED = "ok", "skipped", "failed"
_log = logging.getLogger(__name__)


class TrialTask(NamedTuple):
    """What a worker needs to analyse one trial (all of it small and picklable).

    ``previous_key``: the skip key of the trial's result in the catalog (None: none, or
    ``--force``); a match means the task returns ``skipped`` after hashing the input.
    ``result_dir``: the trial's result folder relative to ``out``.
    """

    trial_id: str
    path: str
    format: str
    out: str
    result_dir: str
    config: AnalysisConfig
    options_sha256: str
    previous_key: str | None = None
    topic_map: str | None = None
    cache_dir: str | None = None
    metadata: Mapping[str, Any] = {}


class TrialOutcome(NamedTuple):
    """What came back: ``status`` ``ok`` / ``skipped`` / ``failed``, the rows, and the cost.

    ``retry``: the failure is not the input's (a lost worker; a file that could not be read
    at all), so the next run tries the trial again; a failure on the input's content is kept
    until the input, the options or the platform version change.
    ``elapsed_s`` / ``cpu_s``: wall and CPU time of the task in the worker process, s (on a
    busy machine the wall time grows, the CPU time much less).
    ``peak_rss_mb``: the worker process's peak resident memory so far, MiB (its high-water
    mark over every task it ran, which bounds what one trial needed).
    """

    trial_id: str
    status: str
    key: Row
    trial: Row | None = None
    cycles: tuple[Row, ...] = ()
    kind: str = ""
    reason: str = ""
    retry: bool = False
    elapsed_s: float = 0.0
    cpu_s: float = 0.0
    peak_rss_mb: float = 0.0
    worker: str = ""


def peak_rss_mb() -> float:
    """This process's peak resident set size, MiB (Linux reports KiB, macOS bytes)."""
    peak = float(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
    return peak / (1024.0 * 1024.0) if sys.platform == "darwin" else peak / 1024.0


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except ValueError:  # not on a dask worker (called directly)
        return f"pid {os.getpid()}"


def key_columns(task: TrialTask, input_sha256: str | None) -> Row:
    """The key columns every catalog row of the trial carries (``schema._KEY_FIELDS``)."""
    key = skip_key(input_sha256, task.options_sha256) if input_sha256 is not None else None
    return {"trial_id": task.trial_id, "source": task.path, "format": task.format, "input_sha256": input_sha256,
            "options_sha256": task.options_sha256, "platform_version": __version__, "skip_key": key}


def failure_row(key: Row, metadata: Mapping[str, Any], kind: str, reason: str, retry: bool) -> Row:
    """The ``failures`` row of a trial that could not be analysed."""
    return {**key, "terrain": partition_value(metadata.get("terrain")), "gait": partition_value(metadata.get("gait")),
            "kind": kind, "reason": reason, "retry": retry}


def _failed(task: TrialTask, digest: str | None, err: Exception, prefix: str = "") -> TrialOutcome:
    """A failure on this trial's input; one without a digest (unreadable) is retried next run."""
    reason = prefix + (" ".join(str(err).split()) or type(err).__name__)
    return TrialOutcome(task.trial_id, FAILED, key_columns(task, digest), kind=type(err).__name__, reason=reason,
                        retry=digest is None)


def _analyse(task: TrialTask, key: Row) -> TrialOutcome:
    job = analyze_into(task.path, Path(task.out) / task.result_dir, task.config, topic_map=task.topic_map,
                       cache_dir=task.cache_dir, report=True, recording=False)
    for note in job.notes:
        _log.warning("%s: %s", task.trial_id, note)
    a = job.analysis
    return TrialOutcome(task.trial_id, OK, key, trial_row(a, key, task.result_dir), tuple(cycle_rows(a, task.trial_id)))


def run_trial(task: TrialTask) -> TrialOutcome:
    """Analyse one trial into ``out/result_dir`` unless its result is current (see :class:`TrialTask`)."""
    t_start, cpu_start = time.perf_counter(), time.process_time()
    digest: str | None = None
    try:
        digest = input_digest(task.path)
        key = key_columns(task, digest)
        if task.previous_key is not None and key["skip_key"] == task.previous_key:
            outcome = TrialOutcome(task.trial_id, SKIPPED, key)
        else:
            outcome = _analyse(task, key)
    except CobraTwinError as err:
        outcome = _failed(task, digest, err)
    except Exception as err:  # noqa: BLE001 - a bug on one trial's data is that trial's failure, logged in full
        _log.exception("trial %s (%s): internal error", task.trial_id, task.path)
        outcome = _failed(task, digest, err, prefix="internal error (a bug): ")
    return outcome._replace(elapsed_s=time.perf_counter() - t_start, cpu_s=time.process_time() - cpu_start,
                            peak_rss_mb=peak_rss_mb(), worker=_worker_name())
