"""Gait segmentation from the commanded joint wave: still start, ramp, steady part, stop, cycles.

The commands say what the robot was asked to do, so they fix the gait's timing on hardware
and twin alike (the measured angles lag and carry the servo play). From ``qcmd`` (N, J):

1. **Moving part**: samples where any command differs from the first (still start) or the
   last (stop) commanded pose by more than ``still_tol_rad``.
2. **Frequency**: the dominant frequency of the commands over the moving part (periodogram
   peak, then refined by least squares on a common-frequency sine fit of every joint).
3. **Envelope**: the wave's amplitude over time, by demodulating every joint at that
   frequency with a one-period boxcar (which removes the 2f term exactly); the **steady
   part** is where the envelope is within ``steady_tol`` of its plateau (the median over the
   moving part where it exceeds half its maximum). The **ramp** is the moving part before it.
4. **Cycles**: whole periods laid end to end from ``settle_periods`` periods after the start
   of the steady part (the body's transient of leaving the ramp) to its end; a log cut
   mid-cycle loses only the cut cycle. In a periodic gait any start phase measures the same
   advance, so none is thrown away waiting for a phase; the gait phase itself (zero where the
   largest-amplitude joint's wave crosses its mean upward, fitted over the steady part) is reported
   with every boundary, so that two runs of the same commands can be laid cycle by cycle.

A caller that knows better can override the frequency and the steady window
(:class:`SegmentOptions`); every detected value is reported in :class:`Segmentation`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize_scalar

from cobra_twin.errors import LocomotionError

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class SegmentOptions:
    """How the gait is segmented; every ``None`` means "detect from the commands".

    Attributes
    ----------
    freq_hz : the gait frequency, Hz (None: the commands' dominant frequency).
    steady_from_s, steady_to_s : the steady window in seconds since the run's t0 (None: detected).
    settle_periods : the first whole cycle starts at least this many gait periods after the
        detected start of the steady part (the body's transient of leaving the ramp).
    still_tol_rad : a command this close to the first/last pose counts as still, rad.
    steady_tol : relative envelope tolerance of the steady part.
    """

    freq_hz: float | None = None
    steady_from_s: float | None = None
    steady_to_s: float | None = None
    settle_periods: float = 0.5
    still_tol_rad: float = math.radians(0.5)
    steady_tol: float = 0.03

    def __post_init__(self) -> None:
        if self.freq_hz is not None and not (math.isfinite(self.freq_hz) and self.freq_hz > 0):
            raise LocomotionError(f"gait frequency {self.freq_hz} Hz must be a positive number")
        if not (math.isfinite(self.settle_periods) and self.settle_periods >= 0):
            raise LocomotionError(f"settle_periods={self.settle_periods} must be >= 0")
        if (self.steady_from_s is not None and self.steady_to_s is not None
                and self.steady_to_s <= self.steady_from_s):
            raise LocomotionError(f"steady window [{self.steady_from_s}, {self.steady_to_s}] s is empty")


@dataclass(frozen=True)
class Segmentation:
    """The gait's timing, seconds since the run's t0 (see the module docstring).

    Attributes
    ----------
    freq_hz : gait frequency, Hz; ``freq_source`` ``commands`` or ``given``.
    move_from_s, move_to_s : first and last moving command (the still start ends, the stop begins).
    steady_from_s, steady_to_s : the steady part (``steady_source`` ``detected`` or ``given``).
    cycle_bounds_s : (K + 1,) boundaries of the K whole steady cycles used.
    phase_ref_s : an instant of zero gait phase (phase = frac(f (t - phase_ref_s))); the
        boundaries all sit at the same phase, ``phase(cycle_bounds_s[0])``.
    amplitude_rad : plateau of the commanded wave's envelope (root-sum-square over joints), rad.
    """

    freq_hz: float
    freq_source: str
    move_from_s: float
    move_to_s: float
    steady_from_s: float
    steady_to_s: float
    steady_source: str
    cycle_bounds_s: F64
    phase_ref_s: float
    amplitude_rad: float

    @property
    def period_s(self) -> float:
        return 1.0 / self.freq_hz

    @property
    def n_cycles(self) -> int:
        return max(int(self.cycle_bounds_s.size) - 1, 0)

    @property
    def ramp_s(self) -> float:
        """Duration from the first moving command to the steady part, s."""
        return self.steady_from_s - self.move_from_s

    def phase(self, t_s: F64) -> F64:
        """Gait phase in [0, 1) at ``t_s`` (seconds since t0)."""
        ph: F64 = np.mod((np.asarray(t_s, np.float64) - self.phase_ref_s) * self.freq_hz, 1.0)
        return ph

    def to_dict(self) -> dict[str, object]:
        return {"freq_hz": self.freq_hz, "freq_source": self.freq_source,
                "move_from_s": self.move_from_s, "move_to_s": self.move_to_s,
                "steady_from_s": self.steady_from_s, "steady_to_s": self.steady_to_s,
                "steady_source": self.steady_source, "ramp_s": self.ramp_s,
                "n_cycles": self.n_cycles, "cycle_bounds_s": [float(x) for x in self.cycle_bounds_s],
                "phase_ref_s": self.phase_ref_s,
                "cycle_start_phase": (float(self.phase(self.cycle_bounds_s[:1])[0])
                                      if self.cycle_bounds_s.size else None),
                "amplitude_rad": self.amplitude_rad}


def _moving_span(t_s: F64, qcmd: F64, tol: float) -> tuple[int, int]:
    dev_start = np.abs(qcmd - qcmd[0]).max(axis=1) > tol
    dev_end = np.abs(qcmd - qcmd[-1]).max(axis=1) > tol
    if not dev_start.any() or not dev_end.any():
        raise LocomotionError("the joint commands never move: no gait to segment")
    i0 = int(np.argmax(dev_start))
    i1 = int(len(t_s) - 1 - np.argmax(dev_end[::-1]))
    if i1 <= i0:
        raise LocomotionError("the joint commands move for less than one sample")
    return max(i0 - 1, 0), min(i1 + 1, len(t_s) - 1)


def _uniform(t_s: F64, qcmd: F64, i0: int, i1: int) -> tuple[F64, F64, float]:
    """Commands of the moving part resampled on a uniform grid (logs jitter and drop)."""
    dt = float(np.median(np.diff(t_s[i0:i1 + 1])))
    if not dt > 0:
        raise LocomotionError("joint command stamps do not advance")
    grid = np.arange(t_s[i0], t_s[i1], dt)
    q = np.column_stack([np.interp(grid, t_s, qcmd[:, j]) for j in range(qcmd.shape[1])])
    return grid, q, dt


def _sine_fit_residual(t: F64, q: F64, f: float) -> float:
    w = 2.0 * math.pi * f * t
    A = np.column_stack([np.sin(w), np.cos(w), np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(A, q, rcond=None)
    return float(np.sum((q - A @ coef) ** 2))


def _dominant_freq(t: F64, q: F64, dt: float) -> float:
    x = q - q.mean(axis=0)
    n = len(t)
    spec = (np.abs(np.fft.rfft(x * np.hanning(n)[:, None], axis=0)) ** 2).sum(axis=1)
    freqs = np.fft.rfftfreq(n, dt)
    spec[0] = 0.0
    k = int(np.argmax(spec))
    if k == 0 or freqs[k] <= 0:
        raise LocomotionError("the joint commands have no periodic component")
    df = freqs[1]
    res = minimize_scalar(lambda f: _sine_fit_residual(t, q, f),
                          bounds=(max(freqs[k] - df, df / 4), freqs[k] + df), method="bounded",
                          options={"xatol": 1e-7})
    return float(res.x)


def _refine_freq(t: F64, q: F64, f: float, span_s: float) -> float:
    half = 0.5 / span_s  # well inside the periodogram's resolution over this span
    res = minimize_scalar(lambda x: _sine_fit_residual(t, q, x), bounds=(f - half, f + half),
                          method="bounded", options={"xatol": 1e-8})
    return float(res.x)


def _envelope(t: F64, q: F64, f: float, dt: float) -> F64:
    """Amplitude of the wave at ``f`` over time (root-sum-square over joints), rad."""
    w = 2.0 * math.pi * f * t
    n_win = max(int(round(1.0 / (f * dt))), 1)
    kernel = np.ones(n_win) / n_win
    x = q - q.mean(axis=0)
    amp2 = np.zeros(len(t))
    for j in range(q.shape[1]):
        i_c = np.convolve(x[:, j] * np.sin(w), kernel, mode="same")
        q_c = np.convolve(x[:, j] * np.cos(w), kernel, mode="same")
        amp2 += 4.0 * (i_c ** 2 + q_c ** 2)
    # the boxcar is cut at the ends: hold the last full-window value there
    h = n_win // 2
    if len(t) > 2 * h + 1:
        amp2[:h] = amp2[h]
        amp2[-h:] = amp2[-h - 1]
    result: F64 = np.sqrt(amp2)
    return result


def _phase_ref(t: F64, q: F64, f: float) -> float:
    """An instant of zero phase of the largest-amplitude joint's wave, s."""
    w = 2.0 * math.pi * f * t
    A = np.column_stack([np.sin(w), np.cos(w), np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(A, q, rcond=None)
    amp = np.hypot(coef[0], coef[1])
    j = int(np.argmax(amp))
    phi = math.atan2(coef[1, j], coef[0, j])  # q_j ~ a sin(w t + phi)
    # zero phase where w t + phi = 0 mod 2 pi, the first such instant at or after t[0]
    t_ref = -phi / (2.0 * math.pi * f)
    return float(t_ref + math.ceil((t[0] - t_ref) * f) / f)


def segment_gait(t_s: F64, qcmd_rad: F64, options: SegmentOptions | None = None) -> Segmentation:
    """Segment a run's gait from its commands (see the module docstring).

    Parameters
    ----------
    t_s : (N,) seconds since the run's t0, increasing.
    qcmd_rad : (N, J) commanded joint angles, rad.
    options : overrides; detection for everything left ``None``.

    Raises
    ------
    LocomotionError
        The commands never move or are not periodic, or the steady part holds no whole cycle
        after the settling cycles.
    """
    opt = options or SegmentOptions()
    t = np.asarray(t_s, np.float64)
    qcmd = np.asarray(qcmd_rad, np.float64)
    if qcmd.ndim != 2 or qcmd.shape[0] != t.size or t.size < 4:
        raise LocomotionError(f"joint commands of shape {qcmd.shape} for {t.size} stamps; need (N >= 4, J)")
    i0, i1 = _moving_span(t, qcmd, opt.still_tol_rad)
    grid, q, dt = _uniform(t, qcmd, i0, i1)
    f = opt.freq_hz if opt.freq_hz is not None else _dominant_freq(grid, q, dt)
    if (grid[-1] - grid[0]) * f < 1.0:
        raise LocomotionError(f"the commands move for {grid[-1] - grid[0]:.1f} s, less than one gait "
                              f"cycle ({1.0 / f:.1f} s)")
    env = _envelope(grid, q, f, dt)
    plateau = float(np.median(env[env > 0.5 * env.max()]))
    steady = np.flatnonzero(env >= (1.0 - opt.steady_tol) * plateau)
    s0, s1 = float(grid[steady[0]]), float(grid[steady[-1]])
    if opt.steady_from_s is not None:
        s0 = opt.steady_from_s
    if opt.steady_to_s is not None:
        s1 = opt.steady_to_s
    fit = (grid >= s0) & (grid <= s1)
    if np.count_nonzero(fit) < 4:
        raise LocomotionError(f"the steady part [{s0:.2f}, {s1:.2f}] s holds too few commands")
    if opt.freq_hz is None and (s1 - s0) * f >= 2.0:
        f = _refine_freq(grid[fit], q[fit], f, s1 - s0)  # the ramp's changing amplitude is out now
    t_ref = _phase_ref(grid[fit], q[fit], f)
    first = s0 + opt.settle_periods / f
    n = int(math.floor((s1 - first) * f + 1e-9))
    if n < 1:
        raise LocomotionError(
            f"the steady part [{s0:.1f}, {s1:.1f}] s holds no whole gait cycle ({1.0 / f:.1f} s) after "
            f"{opt.settle_periods:g} settling period(s); record longer or give the steady window")
    bounds = first + np.arange(n + 1) / f
    given = opt.steady_from_s is not None or opt.steady_to_s is not None
    return Segmentation(freq_hz=float(f), freq_source="given" if opt.freq_hz is not None else "commands",
                        move_from_s=float(t[i0]), move_to_s=float(t[i1]), steady_from_s=s0, steady_to_s=s1,
                        steady_source="given" if given else "detected", cycle_bounds_s=bounds,
                        phase_ref_s=float(t_ref), amplitude_rad=plateau)
