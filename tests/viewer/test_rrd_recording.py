"""trial.rrd read back with rerun's own reader (``rerun.chunk.RrdReader``): entities, rows, values, blueprint.

The hardware side is the session's analysed rigid trial, saved as a result folder; the twin
side a short real twin run (PyBullet) put on the log's clock, as a replay is.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pytest

from cobra_twin.model.kinematics import matrix_from_quat_xyzw
from cobra_twin.model.spec import COBRA

TWIN_S = 2.0


@pytest.fixture(scope="module")
def result_folder(rigid_analysis: Any, tmp_path_factory: pytest.TempPathFactory) -> Path:
    from cobra_twin.pipeline import write_analysis

    return write_analysis(rigid_analysis, tmp_path_factory.mktemp("viewer") / "rigid")


@pytest.fixture(scope="module")
def twin(result_folder: Path) -> tuple[Any, pd.DataFrame]:
    """A 2 s twin run of gait1 on the log's clock, and its contact truth as a contact table."""
    from cobra_twin.sim.gaits import gait1
    from cobra_twin.sim.run_view import run_of
    from cobra_twin.sim.twin import Twin
    from cobra_twin.viewer import inputs_from_folder

    t0 = inputs_from_folder(result_folder, images=False).hw.t_ns[0]
    sim = Twin().run(gait1(freq_hz=0.4), TWIN_S)
    run = run_of(sim, t0_ns=int(t0))
    contacts = sim.contacts.assign(t_ns=int(t0) + np.rint(sim.t_s * 1e9).astype(np.int64))
    return run, contacts


@pytest.fixture(scope="module")
def trial(rigid_trial: Path) -> Any:
    """The log, opened once: its images for the recording, its joint stamps for the checks."""
    from cobra_twin.ingest import open_trial

    return open_trial(rigid_trial)


@pytest.fixture(scope="module")
def recording(result_folder: Path, trial: Any, twin: tuple[Any, pd.DataFrame]) -> Any:
    from cobra_twin.viewer import RECORDING_NAME, inputs_from_folder, save_recording

    run, contacts = twin
    inputs = inputs_from_folder(result_folder, twin=run, twin_contacts=contacts, images=False)
    return save_recording(replace(inputs, images=trial.images), result_folder / RECORDING_NAME)


@pytest.fixture(scope="module")
def data(recording: Any) -> dict[str, dict[str, list[Any]]]:
    return _read(recording.path)


def _chunks(path: Path, blueprint: bool = False) -> Iterator[Any]:
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    stores = reader.blueprints() if blueprint else reader.recordings()
    assert len(stores) == 1, f"{path}: {len(stores)} {'blueprint' if blueprint else 'recording'} stores"
    yield from reader.store(store=stores[0]).stream()


def _read(path: Path) -> dict[str, dict[str, list[Any]]]:
    """entity -> column -> values (time-varying chunks concatenated; static ones under 'static:')."""
    out: dict[str, dict[str, list[Any]]] = defaultdict(lambda: defaultdict(list))
    for chunk in _chunks(path):
        batch: pa.RecordBatch = chunk.to_record_batch()
        for name in batch.schema.names:
            key = f"static:{name}" if chunk.is_static else name
            col = batch.column(name)
            if pa.types.is_timestamp(col.type):  # the timeline, as int64 ns
                col = col.cast(pa.int64())
            out[chunk.entity_path][key].extend(col.to_pylist())
    return out


def _hw_run(folder: Path) -> Any:
    """The headline hardware run of a result folder, read whole (what the recording draws by columns)."""
    import json

    from cobra_twin.locomotion.run_table import run_from_table

    doc = json.loads((folder / "metrics.json").read_text())
    source = doc["locomotion"]["pose_source"]
    return run_from_table(pd.read_parquet(folder / f"run_{source}.parquet"), doc["runs"][source])


def _stamps(col: list[Any]) -> np.ndarray:
    return np.asarray(col, dtype=np.int64)


def test_entities_rows_and_values_against_the_log(recording: Any, data: Any, result_folder: Path, trial: Any,
                                                  twin: tuple[Any, pd.DataFrame]) -> None:
    from cobra_twin.viewer import TIMELINE

    hw = _hw_run(result_folder)
    joints = trial.samples("joint_states")["t_ns"].to_numpy(np.int64)
    in_run = joints[(joints >= hw.t_ns[0]) & (joints <= hw.t_ns[-1])]
    run, _ = twin
    assert "/verdict" in data  # the analysis's verdict travels with the figures
    n_links, n_joints = COBRA.n_modules, COBRA.n_joints

    # every joint sample of the log the hardware run covers: one row of links, head and each series
    for entity in ["/hw/robot/links", "/hw/head"] + [f"/hw/q_deg/joint_{k:02d}" for k in range(1, n_joints + 1)]:
        assert len(data[entity][TIMELINE]) == in_run.size, entity
    np.testing.assert_array_equal(_stamps(data["/hw/q_deg/joint_05"][TIMELINE]), in_run)
    q5 = np.array(data["/hw/q_deg/joint_05"]["Scalars:scalars"]).ravel()
    np.testing.assert_allclose(q5, np.degrees(hw.q_rad[:, 4]), atol=1e-9)
    assert len(data["/hw/tau_nm/joint_11"][TIMELINE]) == in_run.size
    # the twin: one row per twin sample, on the log's clock
    for entity in ["/sim/robot/links", "/sim/q_deg/joint_01", "/sim/tau_nm/joint_01", "/sim/contact/link_00"]:
        assert entity in data, f"{entity} missing from {sorted(data)[:12]}..."
    assert len(data["/sim/robot/links"][TIMELINE]) == len(run.t_ns)
    assert _stamps(data["/sim/q_deg/joint_01"][TIMELINE])[0] == hw.t_ns[0]
    # residual where both exist, 12 contact points per contact sample, 2 Hz of left images
    covered = hw.t_ns[(hw.t_ns >= run.t_ns[0]) & (hw.t_ns <= run.t_ns[-1])]
    assert len(data["/hw/tau_residual_nm/joint_03"][TIMELINE]) == covered.size
    contact_t = pd.read_parquet(result_folder / "contact_timeline.parquet")["t_ns"].to_numpy(np.int64)
    assert len(data["/hw/contact_points"][TIMELINE]) == int(((contact_t >= hw.t_ns[0]) & (contact_t <= hw.t_ns[-1])).sum())
    assert {len(p) for p in data["/hw/contact_points"]["Points3D:positions"]} == {n_links}
    # static data shadows temporal data of the same component in the viewer: none may be static
    for entity in ("/hw/contact_points", "/hw/robot/links", "/hw/head", "/sim/robot/links"):
        # components only ("Archetype:field"); row ids and timelines are bookkeeping
        moving = {k for k in data[entity] if not k.startswith("static:") and ":" in k}
        assert not {f"static:{k}" for k in moving} & set(data[entity]), entity
    n_img = len(data["/hw/camera/left"][TIMELINE])
    frames = trial.images.t_ns[(trial.images.t_ns >= hw.t_ns[0]) & (trial.images.t_ns <= hw.t_ns[-1])]
    assert len(frames) > 4 * n_img, f"{n_img} of {len(frames)} frames kept: not subsampled"
    assert abs(n_img - 2.0 * hw.duration_s) <= 1.5, f"{n_img} images for {hw.duration_s:.1f} s at 2 Hz"
    assert n_img == recording.n_images
    assert bytes(data["/hw/camera/left"]["EncodedImage:blob"][0][0])[:2] == b"\xff\xd8"  # JPEG
    # the estimate's path (its own frame) starts where the headline's does; the headline's is as logged
    est = np.array(data["/hw/head_path/estimate"]["static:LineStrips3D:strips"][0][0])
    mocap = np.array(data["/hw/head_path/mocap"]["static:LineStrips3D:strips"][0][0])
    np.testing.assert_allclose(est[0], hw.head_p_m[0], atol=1e-5)
    np.testing.assert_allclose(mocap, hw.head_p_m, atol=1e-5)


def test_capsules_sit_on_the_run_link_centres(data: Any, result_folder: Path) -> None:
    """The capsules' midpoints (start + half the segment along their +z) are the run's link centres."""
    hw = _hw_run(result_folder)
    links = data["/hw/robot/links"]
    start = np.array(links["Capsules3D:translations"], dtype=np.float64)  # (N, L, 3)
    quat = np.array(links["Capsules3D:quaternions"], dtype=np.float64)
    seg = float(links["static:Capsules3D:lengths"][0][0])
    mid = start + matrix_from_quat_xyzw(quat)[..., :, 2] * (seg / 2.0)
    np.testing.assert_allclose(mid, hw.link_p_m, atol=1e-4)
    assert seg == pytest.approx(COBRA.module_length_m - 2 * COBRA.radius_m, abs=1e-6)


def test_blueprint_is_stored_with_both_3d_views_the_image_and_the_plots(recording: Any) -> None:
    views: dict[str, dict[str, Any]] = defaultdict(dict)
    for chunk in _chunks(recording.path, blueprint=True):
        if not chunk.entity_path.startswith("/view/") or chunk.entity_path.endswith("ViewContents"):
            continue
        batch = chunk.to_record_batch()
        for col in ("ViewBlueprint:class_identifier", "ViewBlueprint:display_name", "ViewBlueprint:space_origin"):
            if col in batch.schema.names:
                views[chunk.entity_path][col.split(":")[1]] = batch.column(col).to_pylist()[-1][0]
    kinds = sorted((v["class_identifier"], v.get("space_origin", "")) for v in views.values())
    assert ("3D", "/hw") in kinds and ("3D", "/sim") in kinds, kinds
    assert ("2D", "/hw/camera/left") in kinds, kinds
    plots = sorted(v["display_name"] for v in views.values() if v["class_identifier"] == "TimeSeries")
    assert len(plots) == 4 and any("residual" in p for p in plots) and any("contact" in p for p in plots), plots


def test_size_is_bounded(recording: Any) -> None:
    per_s = recording.bytes_per_log_s
    print(f"trial.rrd: {recording.n_bytes} bytes, {per_s:.0f} bytes per log second")
    assert per_s < 400_000, f"{per_s:.0f} B per log second"


def test_view_verb_writes_a_result_folder_recording_without_its_log(result_folder: Path, tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """`cobra-twin view RESULT --save`: the runs and contacts from the folder; a missing log costs only the image."""
    from rerun.chunk import RrdReader

    from cobra_twin.cli import main

    out = tmp_path / "x.rrd"
    assert main(["view", str(result_folder), "--save", str(out), "--log", str(tmp_path / "gone.mcap")]) == 0
    captured = capsys.readouterr()
    assert f"recording: {out}:" in captured.out and "kB per log second" in captured.out
    assert "stereo images left out" in captured.err and "no twin run" not in captured.err  # replayed: /sim drawn
    entities = {line.split()[0] for line in RrdReader(out).store().summary().splitlines()}
    assert "/hw/robot/links" in entities and "/hw/camera/left" not in entities
    assert "/sim/robot/links" in entities  # the analysis replayed the trial: its twin run is in the folder


def test_the_recording_carries_the_verdict(result_folder: Path, tmp_path: Path) -> None:
    """A degraded trial says so in the viewer too (the /verdict text; its entity is checked above)."""
    import json
    import shutil

    from cobra_twin.viewer import inputs_from_folder

    assert inputs_from_folder(result_folder, images=False).verdict == "ok"
    copy = Path(shutil.copytree(result_folder, tmp_path / "degraded"))
    metrics = json.loads((copy / "metrics.json").read_text())
    metrics["verdict"] = {"degraded": True, "reasons": ["imu: 2 gaps"]}
    (copy / "metrics.json").write_text(json.dumps(metrics))
    assert inputs_from_folder(copy, images=False).verdict == "DEGRADED: imu: 2 gaps"


def test_rows_sent_in_windows_read_back_as_sent_whole(result_folder: Path, tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    # the recording sends every entity SEND_ROWS rows at a time (bounded memory): a window size
    # that divides nothing must give the same entities, rows and values as one send per entity
    import cobra_twin.viewer.recording as recording
    from cobra_twin.viewer import inputs_from_folder, save_recording

    inputs = inputs_from_folder(result_folder, images=False)
    n = len(inputs.hw.t_ns)
    monkeypatch.setattr(recording, "SEND_ROWS", n + 1)
    whole = _read(save_recording(inputs, tmp_path / "whole.rrd").path)
    monkeypatch.setattr(recording, "SEND_ROWS", 97)
    windowed = _read(save_recording(inputs, tmp_path / "windowed.rrd").path)
    assert n > 3 * 97
    assert sorted(windowed) == sorted(whole)
    for entity, columns in whole.items():
        if entity == "/__properties":
            continue  # the recording's own start time
        assert set(windowed[entity]) == set(columns), entity
        for name, values in columns.items():
            if "RowId" in name:
                continue  # row ids are unique per row written, not data
            assert windowed[entity][name] == values, (entity, name)


def test_runs_read_by_columns_record_as_the_runs_read_whole(result_folder: Path, tmp_path: Path) -> None:
    # the recording reads the folder's runs a block of columns at a time (StoredRun); the same
    # runs read whole into memory (HeldRun of run_from_table) must give the same file contents
    from dataclasses import replace

    from cobra_twin.viewer import inputs_from_folder, save_recording
    from cobra_twin.viewer.inputs import HeldRun, StoredRun

    stored = inputs_from_folder(result_folder, images=False)
    assert all(isinstance(r, StoredRun) for r in stored.hw_runs.values()) and isinstance(stored.twin, StoredRun)

    def whole(run: Any) -> HeldRun:
        from cobra_twin.locomotion.run_table import run_from_table

        return HeldRun(run_from_table(pd.read_parquet(run.path), run.header))

    assert stored.twin is not None
    held = replace(stored, hw_runs={s: whole(r) for s, r in stored.hw_runs.items()}, twin=whole(stored.twin))
    by_columns = _read(save_recording(stored, tmp_path / "columns.rrd").path)
    read_whole = _read(save_recording(held, tmp_path / "whole.rrd").path)
    assert sorted(by_columns) == sorted(read_whole) and "/sim/robot/links" in by_columns
    for entity, columns in read_whole.items():
        if entity == "/__properties":
            continue
        for name, values in columns.items():
            if "RowId" not in name:
                assert by_columns[entity][name] == values, (entity, name)
