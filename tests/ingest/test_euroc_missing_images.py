"""EuRoC image files listed in ``data.csv`` but absent on disk: lost, in the report (issue 11)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from cobra_twin.errors import IngestError
from cobra_twin.ingest import open_trial

T0 = 1_403_715_523_912_140_000
PERIOD_NS = 50_000_000
N_FRAMES = 5


def _pixels(cam: int, k: int) -> np.ndarray:
    return np.full((6, 8), 10 * k + 100 * cam, dtype=np.uint8)


def _euroc(root: Path, missing: dict[str, list[int]]) -> Path:
    """A EuRoC folder with cam0/cam1 of N_FRAMES frames; ``missing[cam]`` rows have no file."""
    for c, cam in enumerate(("cam0", "cam1")):
        (root / "mav0" / cam / "data").mkdir(parents=True)
        rows = ["#timestamp [ns],filename"]
        for k in range(N_FRAMES):
            t = T0 + k * PERIOD_NS
            rows.append(f"{t},{t}.png")
            if k not in missing.get(cam, []):
                cv2.imwrite(str(root / "mav0" / cam / "data" / f"{t}.png"), _pixels(c, k))
        (root / "mav0" / cam / "data.csv").write_text("\n".join(rows) + "\n")
    return root


def test_missing_image_files_are_reported_lost(tmp_path: Path) -> None:
    trial = open_trial(_euroc(tmp_path / "seq", {"cam0": [1, 3]}))
    (loss,) = trial.report.losses
    assert (loss.topic, loss.count) == ("/cam0", 2)
    assert (loss.t_first_ns, loss.t_last_ns) == (T0 + PERIOD_NS, T0 + 3 * PERIOD_NS)
    assert "cam0/data.csv" in loss.reason and f"{T0 + PERIOD_NS}.png" in loss.reason
    assert not trial.report.ok
    assert trial.report.to_dict()["losses"][0]["count"] == 2
    assert trial.topics["/cam0"].count == 3 and trial.topics["/cam1"].count == N_FRAMES


def test_image_index_holds_only_the_frames_on_disk(tmp_path: Path) -> None:
    trial = open_trial(_euroc(tmp_path / "seq", {"cam0": [1, 3], "cam1": [4]}))
    images = trial.images
    assert images is not None
    np.testing.assert_array_equal(images.t_ns, T0 + PERIOD_NS * np.array([0, 2, 4]))
    np.testing.assert_array_equal(images.left(1), _pixels(0, 2))  # row 2 of data.csv, not row 1
    np.testing.assert_array_equal(images.right(1), _pixels(1, 2))
    with pytest.raises(IngestError, match="no frame stamped"):  # cam1's last frame is lost too
        images.right(2)
    assert {(l.topic, l.count) for l in trial.report.losses} == {("/cam0", 2), ("/cam1", 1)}


def test_complete_folder_has_no_losses(tmp_path: Path) -> None:
    trial = open_trial(_euroc(tmp_path / "seq", {}))
    assert trial.report.losses == () and trial.images is not None and len(trial.images) == N_FRAMES
