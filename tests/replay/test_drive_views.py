"""``drive(keep_sim=False)`` (the run view and contacts recorded as the twin runs, as ``analyze``
replays) gives the replay of ``drive(keep_sim=True)`` (the view of the twin's tables), bit for bit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("pybullet")

from cobra_twin.replay.drive import CommandTrack, ReplayStart, drive, twin_contacts  # noqa: E402


def test_the_recorded_view_is_the_tables_view() -> None:
    from cobra_twin.sim.gaits import make_gait
    from cobra_twin.sim.run_view import run_of
    from cobra_twin.sim.twin import Twin

    made = run_of(Twin().run(make_gait("gait1", freq_hz=0.5), 1.2), name="made")
    track, start = CommandTrack(made.t_ns, made.qcmd_rad), ReplayStart.of_run(made)
    kept = drive(track, start, 1.0, "rigid", keep_sim=True, t0_ns=made.t0_ns + 5)
    lean = drive(track, start, 1.0, "rigid", keep_sim=False, t0_ns=made.t0_ns + 5)
    assert kept.sim is not None and lean.sim is None and lean.contacts is not None
    np.testing.assert_array_equal(twin_contacts(lean), twin_contacts(kept))
    assert lean.view_only().contacts is None and lean.view_only().run is lean.run
    for f in dataclasses.fields(kept.run):
        a, b = getattr(lean.run, f.name), getattr(kept.run, f.name)
        if isinstance(b, np.ndarray):
            np.testing.assert_array_equal(a, b, err_msg=f.name)
        else:
            assert a == b, f.name
