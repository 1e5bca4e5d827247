"""Fixtures every test folder shares: the real logs' folder, and generated trials made once per session.

The generated trials are short (10 s at 0.4 Hz: two to three whole steady cycles) so that the
default test run stays within its budget; every test that needs a whole trial analysed uses
these instead of generating its own.
"""

from __future__ import annotations

from pathlib import Path

import pytest

SHARED_DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data`` (real logs of other projects; read-only, never copied)."""
    if not SHARED_DATA.exists():
        pytest.fail(f"the real test logs are missing at {SHARED_DATA.resolve()}; they come with the checkout's "
                    f"shared/ folder")
    return SHARED_DATA.resolve()


def _generate(tmp: Path, terrain: str, seed: int) -> Path:
    from cobra_twin.datasets.bag_export import write_trial
    from cobra_twin.datasets.trial import TrialConfig, generate_trial

    cfg = TrialConfig(gait="gait1", terrain=terrain, freq_hz=0.4, duration_s=10.0, seed=seed,
                      trial_id=f"fixture_gait1_{terrain}_f040")
    return write_trial(generate_trial(cfg).recording, tmp / f"{cfg.trial_id}.mcap", "mcap", "png")


@pytest.fixture(scope="session")
def rigid_trial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 10 s gait1 trial at 0.4 Hz on rigid ground, with mocap and PNG stereo (MCAP)."""
    return _generate(tmp_path_factory.mktemp("trials"), "rigid", 11)


class StageLog:
    """A :class:`cobra_twin.ingest.progress.StageProgress` that keeps what it was told:
    ``stages`` holds ``[name, units announced, units updated]`` per stage, in order."""

    def __init__(self) -> None:
        self.stages: list[list[object]] = []

    def stage(self, name: str, units: int | None = None) -> None:
        self.stages.append([name, units, 0])

    def update(self, n: int = 1) -> None:
        self.stages[-1][2] = int(self.stages[-1][2]) + n  # type: ignore[call-overload]


@pytest.fixture(scope="session")
def rigid_analysis_stages() -> StageLog:
    """The progress :func:`rigid_analysis` reported (filled when that fixture is made)."""
    return StageLog()


@pytest.fixture(scope="session")
def rigid_analysis(rigid_trial: Path, rigid_analysis_stages: StageLog):  # type: ignore[no-untyped-def]
    """:func:`cobra_twin.pipeline.analyze_trial` of :func:`rigid_trial`, once per session."""
    from cobra_twin.pipeline import analyze_trial

    return analyze_trial(rigid_trial, progress=rigid_analysis_stages)
