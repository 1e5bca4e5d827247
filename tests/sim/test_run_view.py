"""The run view recorded as the twin runs (``record_view``) is the view of the run's tables
(``run_of``, and the contact states of the tables' samples it keeps), bit for bit, in blocks of any size."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("pybullet")

import cobra_twin.sim.recording as recording  # noqa: E402
from cobra_twin.model.servo import ServoModel  # noqa: E402
from cobra_twin.sim.gaits import make_gait  # noqa: E402
from cobra_twin.sim.run_view import record_view, run_of, view_stride  # noqa: E402
from cobra_twin.sim.twin import SimConfig, Twin  # noqa: E402


@pytest.mark.parametrize("profile, rate_hz, block", [("paper", 100.0, 47), ("fast", None, 10**9)])
def test_recorded_view_equals_the_view_of_the_tables(monkeypatch: pytest.MonkeyPatch, profile: str,
                                                     rate_hz: float | None, block: int) -> None:
    twin = Twin(config=SimConfig.profile(profile, start_xy_m=(0.3, -0.2), start_heading_rad=0.7))
    gait, servo = make_gait("gait1", freq_hz=0.5), ServoModel()
    sim = twin.run(gait, 0.75)
    view = run_of(sim, rate_hz=rate_hz, t0_ns=123_000_000_000, servo=servo, name="v")
    contacts = sim.contacts.filter(like="contact_").to_numpy(bool)[::view_stride(sim.t_s, rate_hz)]
    monkeypatch.setattr(recording, "BLOCK_STEPS", block)
    run, recorded = record_view(twin, gait, 0.75, rate_hz=rate_hz, t0_ns=123_000_000_000, servo=servo, name="v")
    assert contacts.any() and recorded.dtype == bool
    np.testing.assert_array_equal(recorded, contacts)
    for f in dataclasses.fields(view):
        a, b = getattr(run, f.name), getattr(view, f.name)
        if isinstance(b, np.ndarray):
            assert a.shape == b.shape and a.dtype == b.dtype and a.flags.c_contiguous == b.flags.c_contiguous, f.name
            np.testing.assert_array_equal(a, b, err_msg=f.name)
        else:
            assert a == b, f.name


def test_row_spool_gives_back_the_blocks_appended_in_one_piece() -> None:
    from cobra_twin.sim.run_view import RowSpool

    rng = np.random.default_rng(3)
    spool = RowSpool({"x": ((4, 3), np.dtype(np.float64)), "on": ((4,), np.dtype(bool))})
    xs = [rng.standard_normal((n, 4, 3)) for n in (5, 1, 7)]
    ons = [rng.random((n, 4)) > 0.5 for n in (5, 1, 7)]
    for x, on in zip(xs, ons, strict=True):
        spool.append({"x": x[:, :, :], "on": on})
    with pytest.raises(ValueError):
        spool.append({"x": xs[0]})
    out = spool.read()
    assert out["x"].flags.c_contiguous and out["on"].dtype == bool
    np.testing.assert_array_equal(out["x"], np.concatenate(xs))
    np.testing.assert_array_equal(out["on"], np.concatenate(ons))
