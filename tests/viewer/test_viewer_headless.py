"""trial.rrd opened in a real rerun viewer (headless): every view of the blueprint draws without a report.

Needs a graphics adapter; on a machine without a GPU, Mesa's software Vulkan (Debian's
``mesa-vulkan-drivers``, lavapipe) serves. Slow (the viewer starts, loads, paints): ``-m slow``.
A screenshot of the whole viewer and of the two 3-D views is kept in the test's folder.
"""

from __future__ import annotations

import socket
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytestmark = pytest.mark.slow


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def viewer(monkeypatch: pytest.MonkeyPatch) -> Any:
    import rerun as rr

    exe = Path(sys.executable).with_name("rerun")
    if not exe.exists():
        pytest.skip(f"no rerun viewer executable beside {sys.executable}")
    monkeypatch.setenv("WGPU_BACKEND", "vulkan")
    try:
        v = rr.Viewer.spawn(headless=True, port=_free_port(), hide_welcome_screen=True, executable_path=str(exe),
                            extra_args=["--window-size", "1800x1100"])
    except Exception as err:  # noqa: BLE001 - the viewer's start-up failure names the missing graphics
        pytest.skip(f"SKIPPED LOUDLY: the rerun viewer cannot start here ({err}); install a Vulkan driver, e.g. "
                    f"'apt-get install -y mesa-vulkan-drivers'")
    yield v
    v.quit()


def test_the_viewer_draws_every_view(viewer: Any, rigid_analysis: Any, rigid_trial: Path, tmp_path: Path) -> None:
    from cobra_twin.pipeline import write_analysis
    from cobra_twin.sim.gaits import gait1
    from cobra_twin.sim.run_view import run_of
    from cobra_twin.sim.twin import Twin
    from cobra_twin.viewer import inputs_from_folder, write_recording

    folder = write_analysis(rigid_analysis, tmp_path / "rigid")
    hw = inputs_from_folder(folder, images=False).hw
    sim = Twin().run(gait1(freq_hz=0.4), 4.0)
    contacts = sim.contacts.assign(t_ns=int(hw.t_ns[0]) + np.rint(sim.t_s * 1e9).astype(np.int64))
    path = write_recording(folder, rigid_trial, twin=run_of(sim, t0_ns=int(hw.t_ns[0])), twin_contacts=contacts).path
    assert path is not None
    viewer.open(str(path))
    deadline = time.monotonic() + 60
    while viewer.get_state().loading and time.monotonic() < deadline:
        time.sleep(1)
    viewer.set_time("log_clock", timestamp=np.datetime64(int(hw.t_ns[0]) + 2_000_000_000, "ns"), play_state="paused")
    time.sleep(2)
    views = viewer.get_state().views
    kinds = sorted((v.view_class, v.origin) for v in views)
    assert ("3D", "/hw") in kinds and ("3D", "/sim") in kinds and ("2D", "/hw/camera/left") in kinds, kinds
    assert sum(k == "TimeSeries" for k, _ in kinds) == 4, kinds
    assert all(not v.reports for v in views), [(v.name, v.reports) for v in views if v.reports]
    viewer.save_screenshot(str(tmp_path / "viewer.png"))
    for v in views:
        if v.view_class == "3D":
            viewer.save_screenshot(str(tmp_path / f"view_{v.name}.png"), view_id=v.view_id)
    shots = sorted(tmp_path.glob("*.png"))
    assert len(shots) == 3 and all(p.stat().st_size > 10_000 for p in shots), shots
    print(f"screenshots: {', '.join(map(str, shots))}")
