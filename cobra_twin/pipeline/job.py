"""One trial from its log to a finished result folder: the analysis, its results, its report
and its rerun recording.

The unit of work that ``analyze``, ``demo`` and every campaign task share, so that a trial
analysed on a Dask worker leaves the same folder as one analysed at the command line. The
report and the recording are drawn from the saved folder (``reports``, ``viewer``); either
failing leaves the results in place and says why in the job's notes.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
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


class AnalysedTrial(NamedTuple):
    """A trial whose results are written and whose recording and report are still to be drawn
    (:func:`write_trial_extras`): its summary, its folder, its log and the log's image index
    (closed: it reopens the log on first use, so a set of trials holds no file open)."""

    summary: TrialSummary
    folder: Path
    log: str | os.PathLike[str]
    images: ImageIndex | None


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
    progress = reporting_to(progress)
    a, out, images = _analysed(log, folder, config, _whole, topic_map=topic_map, cache_dir=cache_dir,
                               progress=progress)
    try:
        return TrialJob(a, out, *_write_extras(out, log, topic_map=topic_map, report=report, recording=recording,
                                               images=images, progress=progress))
    finally:
        if images is not None:
            images.close()


def analyze_results_into(log: str | os.PathLike[str], folder: str | os.PathLike[str], config: AnalysisConfig, *,
                         topic_map: str | os.PathLike[str] | None = None,
                         cache_dir: str | os.PathLike[str] | None = None,
                         progress: StageProgress | None = None) -> AnalysedTrial:
    """The first half of :func:`analyze_into`: the analysis and its results, of which only the
    :class:`~cobra_twin.pipeline.kept.TrialSummary` is kept; :func:`write_trial_extras` draws
    the recording and the report from the folder later.

    ``analyze`` over several logs analyses them all first, then draws their recordings and
    reports: the viewer's and the report's imports and buffers (about 120 MB, whatever the
    trial) then never sit under a later trial's analysis. ``progress`` is told of the stages
    :data:`~cobra_twin.pipeline.progress.ANALYSIS_STAGES`.

    Raises
    ------
    CobraTwinError
        As :func:`analyze_into`.
    """
    kept, out, images = _analysed(log, folder, config, summarize, topic_map=topic_map, cache_dir=cache_dir,
                                  progress=reporting_to(progress))
    if images is not None:
        images.close()  # reopened by the recording, on its first frame
    return AnalysedTrial(kept, out, log, images)


def _whole(a: TrialAnalysis) -> TrialAnalysis:
    return a


def _analysed(log: str | os.PathLike[str], folder: str | os.PathLike[str], config: AnalysisConfig,
              keep: Callable[[TrialAnalysis], Kept], *, topic_map: str | os.PathLike[str] | None,
              cache_dir: str | os.PathLike[str] | None,
              progress: StageProgress) -> tuple[Kept, Path, ImageIndex | None]:
    """The analysis and its results; ``keep`` of it (what outlives the results) and the log's
    image index (still open: the caller closes it)."""
    trial = open_for_analysis(log, config, topic_map=topic_map, cache_dir=cache_dir, progress=progress)
    images = trial.images
    try:
        a = analyze(trial, config, progress=progress, cache_dir=cache_dir)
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
    except BaseException:
        if images is not None:
            images.close()
        raise
    return kept, out, images


def write_trial_extras(t: AnalysedTrial, *, topic_map: str | os.PathLike[str] | None = None, report: bool = True,
                       recording: bool = True, progress: StageProgress | None = None,
                       close: bool = True) -> tuple[Path | None, str | None, tuple[str, ...]]:
    """The recording and the report of an analysed trial's folder (images from ``t.images``):
    ``(report.html or None, the recording's line or None, notes)``; never raises for either
    (a note says why one is missing). Closes ``t.images`` unless ``close`` is False (a later
    call draws the recording)."""
    try:
        return _write_extras(t.folder, t.log, topic_map=topic_map, report=report, recording=recording,
                             images=t.images, progress=reporting_to(progress))
    finally:
        if close and t.images is not None:
            t.images.close()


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


@contextmanager
def _arrow_through_malloc() -> Iterator[None]:
    """Arrow's default memory pool set to the C heap's (``system_memory_pool``) inside, restored
    after.

    The recording and the report read their Parquet columns, and rerun builds its Arrow arrays,
    through Arrow's default pool; mimalloc's pages stay apart from the heap numpy and Python
    allocate from, so they added to the stage's peak instead of being reused by it. Measured on
    a 120 s trial's folder (recording then report, as here): peak 415 MB with mimalloc, 374 MB
    through malloc (387 / 361 MB on the 20 s one).
    """
    import pyarrow as pa  # type: ignore[import-untyped]  # pyarrow ships no type stubs

    before = pa.default_memory_pool()
    pa.set_memory_pool(pa.system_memory_pool())
    try:
        yield
    finally:
        pa.set_memory_pool(before)


def _write_extras(out: Path, log: str | os.PathLike[str], *, topic_map: str | os.PathLike[str] | None,
                  report: bool, recording: bool, images: ImageIndex | None,
                  progress: StageProgress) -> tuple[Path | None, str | None, tuple[str, ...]]:
    """The report and the recording of the result folder ``out``: (report, recording line, notes),
    their Arrow buffers from the C heap (:func:`_arrow_through_malloc`).

    The report is drawn first: drawn after the recording it built its page over what rerun's
    threads had left in the heap, and the two stages' peak was 387 / 403 MB on a 20 s / 120 s
    trial's folder; report first, 366 / 375 MB (the recording's own peak then on top, flat).
    """
    with _arrow_through_malloc():
        return _extras(out, log, topic_map=topic_map, report=report, recording=recording, images=images,
                       progress=progress)


def _extras(out: Path, log: str | os.PathLike[str], *, topic_map: str | os.PathLike[str] | None,
            report: bool, recording: bool, images: ImageIndex | None,
            progress: StageProgress) -> tuple[Path | None, str | None, tuple[str, ...]]:
    notes: list[str] = []
    page = None
    if report:
        progress.stage("report")
        from cobra_twin.reports.html import write_trial_report

        try:
            page = write_trial_report(out)
        except CobraTwinError as err:
            notes.append(f"no report: {err}")
        release_freed()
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
    return page, rec_line, tuple(notes)
