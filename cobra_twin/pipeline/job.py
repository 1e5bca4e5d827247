"""One trial from its log to a finished result folder: the analysis, its results, its report
and its rerun recording.

The unit of work that ``analyze``, ``demo`` and every campaign task share, so that a trial
analysed on a Dask worker leaves the same folder as one analysed at the command line. The
report and the recording are drawn from the saved folder (``reports``, ``viewer``); either
failing leaves the results in place and says why in the job's notes.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple, TypeVar

from cobra_twin.errors import CobraTwinError
from cobra_twin.ingest import ImageIndex
from cobra_twin.pipeline.analysis import AnalysisConfig, TrialAnalysis, analyze, open_for_analysis
from cobra_twin.pipeline.kept import TrialSummary, summarize
from cobra_twin.pipeline.memory import release_freed
from cobra_twin.pipeline.output import write_analysis
from cobra_twin.pipeline.progress import StageProgress, reporting_to


class TrialJob(NamedTuple):
    """What :func:`analyze_into` left: the analysis, its folder, and the extras it wrote.

    ``report``: path of ``report.html`` (None: not asked for, or failed; ``notes`` says which).
    ``recording``: one line on ``trial.rrd`` (where, size, rate), or None likewise.
    """

    analysis: TrialAnalysis
    folder: Path
    report: Path | None
    recording: str | None
    notes: tuple[str, ...]


class SummaryJob(NamedTuple):
    """What :func:`analyze_summary_into` left: :class:`TrialJob` with the analysis's summary
    in place of the analysis."""

    summary: TrialSummary
    folder: Path
    report: Path | None
    recording: str | None
    notes: tuple[str, ...]


Kept = TypeVar("Kept")


def analyze_into(log: str | os.PathLike[str], folder: str | os.PathLike[str], config: AnalysisConfig, *,
                 topic_map: str | os.PathLike[str] | None = None, cache_dir: str | os.PathLike[str] | None = None,
                 progress: StageProgress | None = None, report: bool = True, recording: bool = True) -> TrialJob:
    """Analyse ``log`` into ``folder`` (results, then ``report.html`` and ``trial.rrd`` when asked).

    ``progress`` is told of every stage of :func:`~cobra_twin.pipeline.progress.planned_stages`
    as it starts, the messages read counted in "read" and the stereo pairs in "estimate".

    Raises
    ------
    CobraTwinError
        From the analysis or the result writer (nothing is left in ``folder`` then); the
        report and the recording never raise, they leave a note.
    """
    return TrialJob(*_analyze_into(log, folder, config, _whole, topic_map=topic_map, cache_dir=cache_dir,
                                   progress=progress, report=report, recording=recording))


def analyze_summary_into(log: str | os.PathLike[str], folder: str | os.PathLike[str], config: AnalysisConfig, *,
                         topic_map: str | os.PathLike[str] | None = None,
                         cache_dir: str | os.PathLike[str] | None = None, progress: StageProgress | None = None,
                         report: bool = True, recording: bool = True) -> SummaryJob:
    """:func:`analyze_into`, keeping only the analysis's :class:`~cobra_twin.pipeline.kept.TrialSummary`:
    the analysis is let go once its results are written, before the recording and the report
    are drawn from the folder (what ``analyze`` over many logs keeps of each; same folder).

    Raises
    ------
    CobraTwinError
        As :func:`analyze_into`.
    """
    return SummaryJob(*_analyze_into(log, folder, config, summarize, topic_map=topic_map, cache_dir=cache_dir,
                                     progress=progress, report=report, recording=recording))


def _whole(a: TrialAnalysis) -> TrialAnalysis:
    return a


def _analyze_into(log: str | os.PathLike[str], folder: str | os.PathLike[str], config: AnalysisConfig,
                  keep: Callable[[TrialAnalysis], Kept], *, topic_map: str | os.PathLike[str] | None,
                  cache_dir: str | os.PathLike[str] | None, progress: StageProgress | None, report: bool,
                  recording: bool) -> tuple[Kept, Path, Path | None, str | None, tuple[str, ...]]:
    """The analysis, its results, ``keep`` of it (what outlives the results), then the extras."""
    progress = reporting_to(progress)
    trial = open_for_analysis(log, config, topic_map=topic_map, cache_dir=cache_dir, progress=progress)
    images = trial.images
    try:
        a = analyze(trial, config, progress=progress)
        # the trial's tables (every topic of the log, 1 kHz truth included) are not needed past the
        # analysis: released here, before the folder, the recording and the report are written, so
        # they do not sit under those stages' own peaks. The recording takes its images from the
        # log already open (one read of the log per trial).
        del trial
        release_freed()
        out = _write_results(a, folder, progress)
        kept = keep(a)
        del a  # what ``keep`` did not keep is freed before the recording and the report
        release_freed()
        return (kept, out, *_write_extras(out, log, topic_map=topic_map, report=report, recording=recording,
                                           images=images, progress=progress))
    finally:
        if images is not None:
            images.close()


def write_trial_folder(a: TrialAnalysis, folder: str | os.PathLike[str], *, log: str | os.PathLike[str] | None = None,
                       topic_map: str | os.PathLike[str] | None = None, report: bool = True,
                       recording: bool = True, images: ImageIndex | None = None,
                       progress: StageProgress | None = None) -> TrialJob:
    """An analysis's result folder, then its report and its recording (images from ``images``,
    else read from ``log``, default the analysis's source), as :func:`analyze_into` leaves them."""
    progress = reporting_to(progress)
    out = _write_results(a, folder, progress)
    return TrialJob(a, out, *_write_extras(out, log if log is not None else a.source, topic_map=topic_map,
                                           report=report, recording=recording, images=images, progress=progress))


def _write_results(a: TrialAnalysis, folder: str | os.PathLike[str], progress: StageProgress) -> Path:
    progress.stage("write")
    out = write_analysis(a, folder)
    release_freed()  # the tables' Parquet buffers (see pipeline.memory)
    return out


def _write_extras(out: Path, log: str | os.PathLike[str], *, topic_map: str | os.PathLike[str] | None,
                  report: bool, recording: bool, images: ImageIndex | None,
                  progress: StageProgress) -> tuple[Path | None, str | None, tuple[str, ...]]:
    """The recording and the report of the result folder ``out``: (report, recording line, notes)."""
    notes: list[str] = []
    rec_line = None
    if recording:
        progress.stage("recording")
        from cobra_twin.viewer import describe, write_recording

        try:
            # what the recording left out (no twin, images a damaged log no longer yields) is in
            # its summary line's counts, not a warning: the results already carry the verdict
            rec_line = describe(write_recording(out, log, topic_map=topic_map, image_index=images))
        except CobraTwinError as err:
            notes.append(f"no recording: {err}")
        release_freed()
    page = None
    if report:
        progress.stage("report")
        from cobra_twin.reports.html import write_trial_report

        try:
            page = write_trial_report(out)
        except CobraTwinError as err:
            notes.append(f"no report: {err}")
        release_freed()
    return page, rec_line, tuple(notes)
