"""Gait segmentation against commands whose still start, ramp, frequency and stop are known."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cobra_twin.errors import LocomotionError
from cobra_twin.locomotion import SegmentOptions, segment_gait
from cobra_twin.sim.gaits import make_gait


def _commands(freq: float, still_s: float, ramp_s: float, duration_s: float,
              stop_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(0.0, duration_s, 0.01)
    gait = make_gait("gait1", freq_hz=freq, ramp_s=ramp_s)
    q = gait.targets(t - still_s)
    q[t < still_s] = 0.0
    if stop_s is not None:
        q[t >= stop_s] = q[np.searchsorted(t, stop_s)]
    return t, q


@pytest.mark.parametrize("freq", [0.2, 0.3, 0.4])
def test_frequency_and_still_start_are_found(freq: float) -> None:
    t, q = _commands(freq, still_s=1.5, ramp_s=2.0, duration_s=25.0)
    seg = segment_gait(t, q)
    assert seg.freq_hz == pytest.approx(freq, rel=1e-4)
    assert seg.freq_source == "commands"
    assert 1.5 <= seg.move_from_s <= 1.5 + 0.4  # the C2 ramp leaves 0.5 deg late
    # the steady part starts after the ramp ends (3.5 s), within the envelope's half period
    assert 3.5 - 0.1 <= seg.steady_from_s <= 3.5 + 0.5 / freq
    assert seg.cycle_bounds_s[0] >= seg.steady_from_s + 0.5 / freq - 1e-6
    assert np.diff(seg.cycle_bounds_s) == pytest.approx(np.full(seg.n_cycles, 1.0 / freq), rel=1e-4)
    assert seg.cycle_bounds_s[-1] <= t[-1]


def test_a_longer_still_start_shifts_every_boundary_by_the_same_delay() -> None:
    a = segment_gait(*_commands(0.3, still_s=1.0, ramp_s=2.0, duration_s=30.0))
    b = segment_gait(*_commands(0.3, still_s=3.0, ramp_s=2.0, duration_s=32.0))
    assert b.steady_from_s - a.steady_from_s == pytest.approx(2.0, abs=0.02)
    assert b.n_cycles == a.n_cycles
    assert b.phase(b.cycle_bounds_s[:1])[0] == pytest.approx(a.phase(a.cycle_bounds_s[:1])[0], abs=0.01)


def test_a_stop_ends_the_steady_part() -> None:
    t, q = _commands(0.4, still_s=1.0, ramp_s=1.0, duration_s=20.0, stop_s=15.0)
    seg = segment_gait(t, q)
    assert seg.move_to_s == pytest.approx(15.0, abs=0.05)
    assert seg.steady_to_s <= 15.0 + 1e-9
    assert seg.cycle_bounds_s[-1] <= 15.0 + 1e-9


def test_overrides_are_used_and_reported() -> None:
    t, q = _commands(0.3, still_s=1.0, ramp_s=2.0, duration_s=25.0)
    seg = segment_gait(t, q, SegmentOptions(freq_hz=0.3, steady_from_s=6.0, steady_to_s=20.0, settle_periods=0))
    assert (seg.freq_source, seg.steady_source) == ("given", "given")
    assert seg.cycle_bounds_s[0] == pytest.approx(6.0)
    assert seg.n_cycles == math.floor(14.0 * 0.3)


def test_phase_is_zero_where_the_largest_wave_crosses_upward() -> None:
    t, q = _commands(0.3, still_s=0.0, ramp_s=1.0, duration_s=20.0)
    seg = segment_gait(t, q)
    steady = t > 5.0
    j = int(np.argmax(np.ptp(q[steady], axis=0)))
    ph = seg.phase(t)
    at_zero = steady & ((ph < 0.004) | (ph > 0.996))
    assert at_zero.sum() >= 4
    # the unbiased gait crosses zero there, going up (a quarter period later it is at its crest)
    assert np.all(np.abs(q[at_zero, j]) < 0.03)
    assert np.all(np.gradient(q[:, j], t)[at_zero] > 0)


def test_still_commands_are_refused() -> None:
    t = np.arange(0.0, 10.0, 0.01)
    with pytest.raises(LocomotionError, match="never move"):
        segment_gait(t, np.zeros((t.size, 11)))


def test_a_run_shorter_than_a_steady_cycle_is_refused() -> None:
    t, q = _commands(0.2, still_s=0.5, ramp_s=2.0, duration_s=7.0)
    with pytest.raises(LocomotionError, match="cycle"):
        segment_gait(t, q)
