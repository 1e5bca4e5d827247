"""Fixtures of the report tests: a result folder as ``analyze`` writes it, a hostile one, and the browser."""

from __future__ import annotations

from pathlib import Path

import pytest

from .browser import find_chromium


@pytest.fixture(scope="session")
def chromium() -> str:
    """The path of headless Chromium; the browser tests are skipped, loudly, only where it is absent."""
    path = find_chromium()
    if path is None:
        pytest.skip("BROWSER TESTS SKIPPED: no chromium binary on this machine (install Debian's 'chromium' "
                    "package: `make test` does so as root with apt-get); the reports were NOT checked in a browser")
    return path


def _analyze_into(analyses: list, out: Path) -> Path:  # type: ignore[type-arg]
    """The result folders, summary and reports exactly as ``analyze`` writes them (cli finish)."""
    from cobra_twin.cli._analysis import finish
    from cobra_twin.pipeline.job import write_trial_folder
    from cobra_twin.pipeline.kept import summarize

    for a in analyses:  # as analyze names them (the file stem); no recording: not what these tests read
        write_trial_folder(a, out / Path(a.source).stem, recording=False)
    finish([summarize(a) for a in analyses], [], out, False, "report tests", False)
    return out


@pytest.fixture(scope="session")
def rigid_results(rigid_analysis, tmp_path_factory: pytest.TempPathFactory) -> Path:  # type: ignore[no-untyped-def]
    """``analyze``'s output folder for the shared rigid trial (trial folder, summary, reports)."""
    return _analyze_into([rigid_analysis], tmp_path_factory.mktemp("rigid_results"))


@pytest.fixture(scope="session")
def hostile_results(rigid_trial: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``analyze``'s output for the first 5 s of the rigid trial (too short for a whole gait
    cycle: the report says so) copied with HTML and script in its metadata, topic names and
    frame ids."""
    from cobra_twin.pipeline import analyze_trial

    from .hostile import hostile_copy

    tmp = tmp_path_factory.mktemp("hostile")
    a = analyze_trial(hostile_copy(rigid_trial, tmp / "hostile.mcap", keep_s=5.0))
    return _analyze_into([a], tmp / "out")
