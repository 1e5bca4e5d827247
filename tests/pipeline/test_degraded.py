"""Degraded input gives a marked, explained result or a one-line refusal, never a confident figure (issue 10).

Each damaged copy of the session's rigid trial (see ``damage``) is made once for the module
and analysed with the fewest sensors its case needs. A result must be marked: the verdict
is degraded with a reason naming the defect, the table says DEGRADED, ``metrics.json``
and ``summary.json`` carry the verdict, and ``--strict`` exits 4. A refusal is exit code
3 (or 2) with exactly one line on stderr, no traceback and no result folder. The undamaged
trial, analysed the same ways, is not degraded, so every test here can fail.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from cobra_twin.cli import main
from cobra_twin.pipeline import AnalysisConfig, TrialAnalysis, analyze_trial

from . import damage

#: Sensors per case: VO only where it is the matter; contacts keep the estimate aided without it.
IMU = "imu"
VO = "imu,vo"
CONTACTS = "imu,contacts"


# ---------------------------------------------------------------- damaged logs, made once


@pytest.fixture(scope="module")
def damaged_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("damaged")


@pytest.fixture(scope="module")
def steady_cycles_ns(rigid_analysis: TrialAnalysis) -> tuple[int, int]:
    """Log-clock span (ns) of the whole steady cycles measured on the undamaged trial."""
    run, loc = rigid_analysis.run, rigid_analysis.locomotion
    assert run is not None and loc is not None and loc.summary.n_cycles >= 2
    b = loc.segmentation.cycle_bounds_s
    return run.t0_ns + round(float(b[0]) * 1e9), run.t0_ns + round(float(b[-1]) * 1e9)


def _make(damaged_dir: Path, name: str, fn: Callable[[Path], Path]) -> Path:
    path = damaged_dir / f"{name}.mcap"
    return path if path.exists() else fn(path)


@pytest.fixture(scope="module")
def no_cameras(rigid_trial: Path, damaged_dir: Path) -> Path:
    """(a) The two image topics hold no message."""
    path = _make(damaged_dir, "no_cameras", lambda p: damage.without_cameras(rigid_trial, p))
    counts = damage.topic_counts(path)
    assert [n for t, n in counts.items() if "image_rect_raw" in t] == [0, 0]
    assert counts[damage.IMU_TOPIC] == damage.topic_counts(rigid_trial)[damage.IMU_TOPIC]
    return path


@pytest.fixture(scope="module")
def no_mocap(rigid_trial: Path, damaged_dir: Path) -> Path:
    """(f) No motion capture: the headline comes from the robot's own estimate."""
    return _make(damaged_dir, "no_mocap", lambda p: damage.without_mocap(rigid_trial, p))


@pytest.fixture(scope="module")
def midpoint_ns(rigid_trial: Path) -> int:
    t0, t1 = damage.message_span_ns(rigid_trial)
    return (t0 + t1) // 2


@pytest.fixture(scope="module")
def cameras_stop_no_mocap(rigid_trial: Path, damaged_dir: Path, midpoint_ns: int) -> Path:
    """(b) + (f) No image after the trial's midpoint, and no motion capture."""
    path = _make(damaged_dir, "cameras_stop_no_mocap", lambda p: damage.cameras_stop_at(
        rigid_trial, p, midpoint_ns, also_drop={damage.MOCAP_TOPIC}))
    n_before = [n for t, n in damage.topic_counts(rigid_trial).items() if "image_rect_raw" in t]
    n_after = [n for t, n in damage.topic_counts(path).items() if "image_rect_raw" in t]
    assert [2 * n for n in n_after] == n_before  # half of the frames are gone
    return path


@dataclass(frozen=True)
class ZeroedChunk:
    path: Path
    chunk_start: int  # byte offset of the chunk record the zeros fall into


@pytest.fixture(scope="module")
def zeroed(rigid_trial: Path, damaged_dir: Path) -> ZeroedChunk:
    """(c) 64 KiB of zeros from the middle of the file."""
    path = _make(damaged_dir, "zeroed", lambda p: damage.zero_bytes(rigid_trial, p, at_fraction=0.5))
    at = rigid_trial.stat().st_size // 2
    with rigid_trial.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    hit = [c.chunk_start_offset for c in summary.chunk_indexes
           if c.chunk_start_offset <= at < c.chunk_start_offset + c.chunk_length]
    assert len(hit) == 1, "the zeros must fall inside one chunk"
    return ZeroedChunk(path, hit[0])


@pytest.fixture(scope="module")
def truncated(rigid_trial: Path, damaged_dir: Path) -> Path:
    """(d) The file cut at 60 % of its size."""
    return _make(damaged_dir, "truncated", lambda p: damage.truncate(rigid_trial, p, fraction=0.6))


@pytest.fixture(scope="module")
def imu_gap_window_ns(steady_cycles_ns: tuple[int, int]) -> tuple[int, int]:
    """1.5 s in the middle of the steady cycles."""
    mid = (steady_cycles_ns[0] + steady_cycles_ns[1]) // 2
    return mid - 750_000_000, mid + 750_000_000


@pytest.fixture(scope="module")
def imu_gap(rigid_trial: Path, damaged_dir: Path, imu_gap_window_ns: tuple[int, int]) -> Path:
    """(e) No IMU message over 1.5 s of the steady part (motion capture kept)."""
    return _make(damaged_dir, "imu_gap", lambda p: damage.imu_gap(rigid_trial, p, *imu_gap_window_ns))


@pytest.fixture(scope="module")
def imu_gap_no_mocap(rigid_trial: Path, damaged_dir: Path, imu_gap_window_ns: tuple[int, int]) -> Path:
    """(e) + (f) The IMU gap, and no motion capture."""
    path = _make(damaged_dir, "imu_gap_no_mocap", lambda p: damage.imu_gap(
        rigid_trial, p, *imu_gap_window_ns, also_drop={damage.MOCAP_TOPIC}))
    lost = damage.topic_counts(rigid_trial)[damage.IMU_TOPIC] - damage.topic_counts(path)[damage.IMU_TOPIC]
    assert lost == pytest.approx(300, abs=2)  # 1.5 s of a 200 Hz IMU
    return path


# ---------------------------------------------------------------- the CLI and what it wrote


@dataclass(frozen=True)
class CliRun:
    code: int
    out: str
    err: list[str]
    out_dir: Path

    def metrics(self, log: Path) -> dict[str, Any]:
        doc: dict[str, Any] = json.loads((self.out_dir / log.stem / "metrics.json").read_text())
        return doc

    def summary(self) -> dict[str, Any]:
        doc: dict[str, Any] = json.loads((self.out_dir / "summary.json").read_text())
        return doc

    def table_verdicts(self) -> list[str]:
        """The verdict column of the table, one entry per analysed trial."""
        return re.findall(r"\s(ok|DEGRADED)$", self.out, flags=re.MULTILINE)


def run_cli(capsys: pytest.CaptureFixture[str], tmp_path: Path, logs: list[Path], sensors: str,
            *extra: str) -> CliRun:
    out_dir = tmp_path / "out"
    # the verdicts are under test: the report, the recording and the replay are other tests' subject
    code = main(["analyze", *map(str, logs), "--out", str(out_dir), "--sensors", sensors,
                 "--no-report", "--no-recording", "--no-replay", *extra])
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err and "Traceback" not in cap.out
    return CliRun(code, cap.out, cap.err.strip().splitlines(), out_dir)


def assert_marked(run: CliRun, log: Path, *needles: str) -> list[str]:
    """A ``--strict`` run of one log that gave a degraded result; returns its reasons.

    Each needle must appear in one of the reasons, in the library's verdict as written to
    ``metrics.json``, ``summary.json`` and the table.
    """
    assert run.code == 4, (run.out, run.err)
    assert len(run.err) == 1 and run.err[0].startswith("cobra-twin: 1 trial(s) computed from degraded input")
    verdict = run.metrics(log)["verdict"]
    assert verdict["degraded"] is True
    reasons: list[str] = verdict["reasons"]
    for needle in needles:
        assert any(needle in r for r in reasons), (needle, reasons)
    [trial] = run.summary()["trials"]
    assert trial["verdict"] == verdict and run.summary()["failed"] == []
    assert run.table_verdicts() == ["DEGRADED"]
    assert all(f"degraded: {r}" in run.out for r in reasons)
    return reasons


def assert_refused(run: CliRun, log: Path, code: int, *needles: str) -> str:
    """One log that could not be analysed: its exit code, one stderr line, no result folder."""
    assert run.code == code, (run.out, run.err)
    assert len(run.err) == 1, run.err
    line = run.err[0]
    assert line.startswith(f"cobra-twin: {log}: ")
    assert all(n in line for n in needles), line
    assert not (run.out_dir / log.stem).exists() and not list(run.out_dir.glob(f".{log.stem}.*"))
    [failed] = run.summary()["failed"]
    assert failed["source"] == str(log) and failed["error"] in line
    return line


def _seconds(pattern: str, reasons: list[str]) -> list[float]:
    """The numbers a reason gives for ``pattern`` (a regex with float groups)."""
    for r in reasons:
        if m := re.search(pattern, r):
            return [float(g) for g in m.groups()]
    raise AssertionError(f"no reason matches {pattern!r}: {reasons}")


# ---------------------------------------------------------------- the undamaged trial


def test_the_undamaged_trial_is_not_degraded(rigid_analysis: TrialAnalysis) -> None:
    assert rigid_analysis.pose_source == "mocap"
    assert rigid_analysis.verdict.degraded is False and rigid_analysis.verdict.reasons == ()
    assert rigid_analysis.validation["losses"] == []


def test_the_undamaged_trial_passes_strict(rigid_trial: Path, capsys: pytest.CaptureFixture[str],
                                           tmp_path: Path) -> None:
    run = run_cli(capsys, tmp_path, [rigid_trial], IMU, "--strict")
    assert run.code == 0 and run.err == []
    assert run.table_verdicts() == ["ok"] and "degraded:" not in run.out
    assert run.metrics(rigid_trial)["verdict"] == {"degraded": False, "reasons": []}
    assert run.metrics(rigid_trial)["advance_per_cycle_m"] == pytest.approx(0.34, abs=0.03)


def test_without_mocap_an_aided_estimate_is_not_degraded(no_mocap: Path) -> None:
    a = analyze_trial(no_mocap, AnalysisConfig(sensors=("imu", "contacts")))
    assert a.pose_source == "estimate" and set(a.by_source) == {"estimate"}
    assert not a.verdict.degraded, a.verdict.reasons
    assert a.displacement_per_cycle_m == pytest.approx(0.34, rel=0.2)


# ---------------------------------------------------------------- (a) cameras missing


def test_cameras_missing_refuses_vo_in_one_line(no_cameras: Path, capsys: pytest.CaptureFixture[str],
                                                tmp_path: Path) -> None:
    run = run_cli(capsys, tmp_path, [no_cameras], VO, "--strict")
    assert_refused(run, no_cameras, 3, "left_image", "/camera/infra1/image_rect_raw")
    assert run.table_verdicts() == [] and "failed: required role left_image" in run.out


def test_cameras_missing_the_other_logs_go_on(no_cameras: Path, truncated: Path,
                                             capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    run = run_cli(capsys, tmp_path, [no_cameras, truncated], VO, "--strict")
    assert_refused(run, no_cameras, 3, "left_image")  # the worst failure's code, not --strict's 4
    assert run.table_verdicts() == ["DEGRADED"]  # the truncated log was analysed all the same
    assert run.metrics(truncated)["verdict"]["degraded"] is True


# ---------------------------------------------------------------- (b) cameras stop half way


def test_cameras_stopping_half_way_mark_the_estimate(cameras_stop_no_mocap: Path, midpoint_ns: int,
                                                     steady_cycles_ns: tuple[int, int],
                                                     capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    run = run_cli(capsys, tmp_path, [cameras_stop_no_mocap], VO, "--strict")
    assert run.metrics(cameras_stop_no_mocap)["locomotion"]["pose_source"] == "estimate"
    reasons = assert_marked(run, cameras_stop_no_mocap, "head estimate unaided (IMU dead reckoning)",
                            "(VO lost track or the cameras stopped)")
    total, window, longest, start = _seconds(
        r"for ([\d.]+) s of the ([\d.]+) s measured, longest ([\d.]+) s from t=\+([\d.]+) s", reasons)
    c0, c1 = steady_cycles_ns
    assert window == pytest.approx((c1 - c0) * 1e-9, abs=0.06)
    assert longest == total == pytest.approx((c1 - midpoint_ns) * 1e-9, abs=0.2)  # the whole second half
    assert start == pytest.approx((midpoint_ns - c0) * 1e-9, abs=0.2)


@pytest.mark.slow
def test_cameras_stopping_with_contacts_still_says_vo_was_lost(cameras_stop_no_mocap: Path) -> None:
    a = analyze_trial(cameras_stop_no_mocap, AnalysisConfig(sensors=("imu", "vo", "contacts")))
    assert a.pose_source == "estimate" and a.verdict.degraded
    [reason] = a.verdict.reasons  # contacts aided the estimate: not dead reckoning, but VO was lost
    assert reason.startswith("VO: no visual odometry for ") and "cameras stopped" in reason


def test_without_mocap_the_vo_estimate_is_not_degraded(no_mocap: Path) -> None:
    a = analyze_trial(no_mocap, AnalysisConfig(sensors=("imu", "vo")))
    assert a.pose_source == "estimate" and not a.verdict.degraded, a.verdict.reasons


# ---------------------------------------------------------------- (c) a zeroed chunk


def test_zeroed_chunk_is_marked_with_what_was_lost(zeroed: ZeroedChunk, capsys: pytest.CaptureFixture[str],
                                                   tmp_path: Path) -> None:
    run = run_cli(capsys, tmp_path, [zeroed.path], IMU, "--strict")
    where = f"chunk at byte {zeroed.chunk_start}"
    reasons = assert_marked(run, zeroed.path, "lost ", where, "joint_states (/joint_states): 1 gap(s)")
    lost = {r.split(" of ")[1].split(":")[0]: int(r.split()[1]) for r in reasons if r.startswith("lost ")}
    assert set(lost) == {"/joint_states", "/joint_commands", "/camera/imu", "/mocap/pose"}  # the streams used
    assert lost["/camera/imu"] == pytest.approx(2 * lost["/joint_states"], rel=0.05)  # 200 Hz vs 100 Hz
    # the headline (mocap) is still a figure, but only with its mark
    assert run.metrics(zeroed.path)["advance_per_cycle_m"] == pytest.approx(0.34, abs=0.03)


# ---------------------------------------------------------------- (d) a truncated file


def test_truncated_file_is_marked_and_gives_no_figure(truncated: Path, capsys: pytest.CaptureFixture[str],
                                                      tmp_path: Path) -> None:
    run = run_cli(capsys, tmp_path, [truncated], IMU, "--strict")
    reasons = assert_marked(run, truncated, "lost part of the file: file truncated at byte", "no locomotion figures")
    assert any(f"truncated at byte {truncated.stat().st_size} " in r for r in reasons)
    m = run.metrics(truncated)
    assert m["advance_per_cycle_m"] is None and m["n_cycles"] == 0  # the steady part was cut: no number at all
    assert any("holds no whole gait cycle" in n for n in m["notes"])


def test_truncated_file_without_strict_exits_0_but_stays_marked(truncated: Path,
                                                                capsys: pytest.CaptureFixture[str],
                                                                tmp_path: Path) -> None:
    run = run_cli(capsys, tmp_path, [truncated], IMU)
    assert run.code == 0 and run.err == []
    assert run.table_verdicts() == ["DEGRADED"] and run.metrics(truncated)["verdict"]["degraded"] is True


# ---------------------------------------------------------------- (e) an IMU gap


def test_imu_gap_is_marked_on_the_mocap_path(imu_gap: Path, capsys: pytest.CaptureFixture[str],
                                             tmp_path: Path) -> None:
    run = run_cli(capsys, tmp_path, [imu_gap], IMU, "--strict")
    assert run.metrics(imu_gap)["locomotion"]["pose_source"] == "mocap"
    reasons = assert_marked(run, imu_gap, "imu (/camera/imu): 1 gap(s)")
    [longest, _at] = _seconds(r"imu \(/camera/imu\): 1 gap\(s\) \(longest ([\d.]+) s at t=([\d.]+) s\)", reasons)
    assert longest == pytest.approx(1.5, abs=0.02)


def test_imu_gap_is_marked_on_the_estimate_path(imu_gap_no_mocap: Path, imu_gap_window_ns: tuple[int, int],
                                                rigid_analysis: TrialAnalysis,
                                                capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    run = run_cli(capsys, tmp_path, [imu_gap_no_mocap], CONTACTS, "--strict")
    assert run.metrics(imu_gap_no_mocap)["locomotion"]["pose_source"] == "estimate"
    reasons = assert_marked(run, imu_gap_no_mocap, "imu (/camera/imu): 1 gap(s)",
                            "IMU: 1 gap(s) inside the measured cycles")
    [inside] = _seconds(r"IMU: 1 gap\(s\) inside the measured cycles, longest ([\d.]+) s", reasons)
    [longest, at] = _seconds(r"\(longest ([\d.]+) s at t=([\d.]+) s\)", reasons)
    assert inside == pytest.approx(1.5, abs=0.02) and longest == pytest.approx(1.5, abs=0.02)
    assert rigid_analysis.run is not None
    assert at == pytest.approx((imu_gap_window_ns[0] - rigid_analysis.run.t0_ns) * 1e-9, abs=0.02)


# ---------------------------------------------------------------- (f) the estimate alone


def test_dead_reckoning_alone_is_marked(no_mocap: Path) -> None:
    a = analyze_trial(no_mocap, AnalysisConfig(sensors=("imu",)))
    assert a.pose_source == "estimate"
    assert a.verdict.degraded
    [reason] = a.verdict.reasons
    assert reason.startswith("head estimate unaided (IMU dead reckoning) for ")
    assert "no aiding sensor among imu" in reason
    loc = a.locomotion
    assert loc is not None
    total, window = _seconds(r"for ([\d.]+) s of the ([\d.]+) s measured", [reason])
    assert total == window == pytest.approx(float(loc.segmentation.cycle_bounds_s[-1]
                                                  - loc.segmentation.cycle_bounds_s[0]), abs=0.06)
