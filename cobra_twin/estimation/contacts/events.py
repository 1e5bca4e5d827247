"""Contact state, onset/lift-off events and duty factors from a per-link contact signal.

State is a two-threshold hysteresis on the estimated normal force (or any per-link score),
thresholds set from the trial's own noise floor: ``on = max(k_on * sigma, f_on)``,
``off = max(k_off * sigma, f_off)``, where ``sigma`` is the white-noise level of the signal
(MAD of its first differences, pooled over links) and ``f_on``/``f_off`` a fixed fraction
of one module's weight, so that a noiseless log does not switch on numerical dust. The
same rule, with the same constants, serves every trial: nothing is tuned per trial.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from scipy.signal import butter, filtfilt

from cobra_twin.errors import ContactError

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class HysteresisConfig:
    """Thresholds as multiples of the noise floor and as floors in newtons.

    ``min_dwell_s`` drops on/off episodes shorter than this: the per-sample force fit hands load
    between neighbouring links from one sample to the next, while a gait's contact phases at
    the paper's 0.2-0.4 Hz last a good part of a second (paper campaign seed 0, 12 s trials,
    observer: state F1 rigid/sand 0.856/0.844 at 0.08 s, 0.856/0.866 at 0.2 s, 0.854/0.881
    at 0.3 s).
    """

    k_on: float = 4.0
    k_off: float = 2.0
    f_on_n: float = 2.0
    f_off_n: float = 1.0
    min_dwell_s: float = 0.2
    min_gap_s: float | None = None

    def __post_init__(self) -> None:
        if not (0 <= self.k_off <= self.k_on and 0 <= self.f_off_n <= self.f_on_n):
            raise ContactError(
                f"hysteresis needs 0 <= off <= on; got k_on {self.k_on}, k_off {self.k_off}, "
                f"f_on {self.f_on_n} N, f_off {self.f_off_n} N"
            )


def signal_noise_floor(signal: FloatArray) -> float:
    """White-noise level of a (N, L) signal: 1.4826 MAD(diff) / sqrt(2), over the samples
    where the signal is active (non-zero), pooled over links; 0 if it never moves."""
    d = np.diff(signal, axis=0)
    active = (signal[1:] != 0) & (signal[:-1] != 0)
    vals = np.abs(d[active]) if active.any() else np.abs(d.ravel())
    return float(1.4826 * np.median(vals) / np.sqrt(2.0)) if vals.size else 0.0


def hysteresis(signal: FloatArray, on: float | FloatArray, off: float | FloatArray) -> BoolArray:
    """Two-threshold switch per column of a (N, L) signal; starts off."""
    n, L = signal.shape
    on_a = np.broadcast_to(np.asarray(on, float), (L,))
    off_a = np.broadcast_to(np.asarray(off, float), (L,))
    state = np.zeros((n, L), bool)
    cur = np.zeros(L, bool)
    for i in range(n):
        cur = np.where(cur, signal[i] > off_a, signal[i] > on_a)
        state[i] = cur
    return state


@dataclass(frozen=True)
class GapFusion:
    """Contact state from force AND kinematic gap.

    A link carries load only where it meets the ground: on rigid ground at zero gap (the
    complementarity of the paper's contact-implicit formulation), on sand while it is sunk,
    which from joint angles shows as a gap of up to a few centimetres above the deepest
    links. Each sample's evidence for contact is the sum of two clipped log-odds terms,
    ``(f - f_mid) / f_mid`` with ``f_mid`` the hysteresis off threshold (noise-floor based,
    see :func:`thresholds`), and ``(gap_mid - gap) / gap_scale``; the on/off sequence of each
    link is the one that maximises the summed evidence less ``switch_cost`` per switch
    (Viterbi, exact). See :data:`GAP_FUSION` for the constants of each ground.

    ``depth_fraction``: on deformable ground, the mid-point is this fraction of the trial's
    own stance depth (see :mod:`depth`; :meth:`at_depth`), ``gap_mid_m`` / ``gap_scale_m``
    then give only the scale's ratio to the mid-point; None: the fixed ``gap_mid_m``.

    ``force_weight_fraction``: the force term's mid-point is at least this fraction of the
    robot's weight (stance as force-plate practice counts it, see ``score_stance``), the
    noise-based one where that is higher; None: the noise-based one alone. ``gap_clip_on``:
    the most evidence for contact a small gap alone can give (a link near the ground need not
    carry load), ``clip`` when None. ``play_sigma``: the gap's evidence weighed down where the
    gear play leaves the gap uncertain (its scale ``sqrt(gap_scale_m^2 + sigma^2)``, ``sigma``
    per link and sample from :func:`~cobra_twin.estimation.contacts.play_gap.gap_play_sigma`).
    """

    gap_mid_m: float
    gap_scale_m: float
    clip: float = 3.0
    switch_cost: float = 10.0
    depth_fraction: float | None = None
    force_weight_fraction: float | None = None
    gap_clip_on: float | None = None
    play_sigma: bool = False

    def __post_init__(self) -> None:
        if not (self.gap_mid_m > 0 and self.gap_scale_m > 0 and self.clip > 0 and self.switch_cost >= 0):
            raise ContactError(f"gap fusion needs positive gap_mid_m, gap_scale_m, clip and a "
                               f"non-negative switch_cost; got {self}")
        if self.depth_fraction is not None and not self.depth_fraction > 0:
            raise ContactError(f"gap fusion depth_fraction {self.depth_fraction}; give a positive fraction or None")
        if self.force_weight_fraction is not None and not 0 < self.force_weight_fraction < 1:
            raise ContactError(f"gap fusion force_weight_fraction {self.force_weight_fraction}; give one in (0, 1) "
                               "or None")
        if self.gap_clip_on is not None and not 0 <= self.gap_clip_on <= self.clip:
            raise ContactError(f"gap fusion gap_clip_on {self.gap_clip_on}; give one in [0, clip = {self.clip}] or None")

    def at_depth(self, depth_m: float) -> GapFusion:
        """The fixed-mid-point fusion for a trial of stance depth ``depth_m`` (m): mid-point
        ``depth_fraction * depth_m``, the scale in the same ratio to it; unchanged without a
        ``depth_fraction`` or a finite positive depth."""
        if self.depth_fraction is None or not (np.isfinite(depth_m) and depth_m > 0):
            return self
        mid = self.depth_fraction * depth_m
        return replace(self, gap_mid_m=mid, gap_scale_m=self.gap_scale_m / self.gap_mid_m * mid, depth_fraction=None)


#: Fusion constants per kind of ground. Rigid: chosen on the paper campaigns of seeds 0 and 5
#: and tested on seed 3 (closing note of issue 6): contact within about a centimetre of the
#: plane under the body (the gap's error behind the servo play is a few mm). Deformable
#: (sand): the links sink by depths that depend on the sand, so the mid-point is 0.8 of the
#: trial's own stance depth (``depth``), 4 cm where none is found: chosen on the stand-in
#: family's training member (``sand_nominal``, issue 12's leave-out study); on the twin's own
#: 20 s gait1 sand trials (0.3 / 0.4 Hz) stance F1 0.901 / 0.927 against 0.888 / 0.927 with
#: the fixed 4 cm mid-point it replaces (scale 1.5 cm, switch cost 10).
GAP_FUSION: dict[str, GapFusion] = {
    "rigid": GapFusion(gap_mid_m=0.01, gap_scale_m=0.008, switch_cost=5.0),
    "deformable": GapFusion(gap_mid_m=0.04, gap_scale_m=0.024, switch_cost=20.0, depth_fraction=0.8),
}


def viterbi_two_state(evidence: FloatArray, switch_cost: float) -> BoolArray:
    """Most likely on/off sequence (N, L) per column of ``evidence`` (log-odds of "on" per
    sample), each switch costing ``switch_cost``; starts in whichever state is cheaper."""
    n, L = evidence.shape
    cost_off = np.zeros(L)
    cost_on = -evidence[0].copy()
    from_on_to_off = np.zeros((n, L), bool)  # back-pointers: best predecessor was "on"
    from_on_to_on = np.zeros((n, L), bool)
    for i in range(1, n):
        switch_off = cost_on + switch_cost
        switch_on = cost_off + switch_cost
        from_on_to_off[i] = switch_off < cost_off
        from_on_to_on[i] = cost_on <= switch_on
        cost_off, cost_on = np.minimum(cost_off, switch_off), np.minimum(cost_on, switch_on) - evidence[i]
    state = np.zeros((n, L), bool)
    cur = cost_on < cost_off
    for i in range(n - 1, -1, -1):
        state[i] = cur
        cur = np.where(cur, from_on_to_on[i], from_on_to_off[i])
    return state


def fused_contact_state(signal: FloatArray, gap_m: FloatArray, config: HysteresisConfig,
                        fusion: GapFusion, down: BoolArray | None = None,
                        weight_n: float | None = None,
                        gap_sigma_m: FloatArray | None = None) -> tuple[BoolArray, float, float, float]:
    """Per-link contact state (N, L) from force and gap (see :class:`GapFusion`),
    and the (sigma, on, off) thresholds of the force term (``off``: its mid-point).

    ``down`` (N,) marks samples where every link is known to be down (a straight robot's
    still start): there the evidence is pinned to "on" (enough to outweigh any switch), so
    the decoder leaves that span only when the gait lifts a link. ``weight_n``: the robot's
    weight (N), needed by a fusion with a ``force_weight_fraction``. ``gap_sigma_m`` (N, L):
    the gaps' uncertainty from the gear play (m), needed by a fusion with ``play_sigma``.
    """
    sigma, on, off = thresholds(signal, config)
    if fusion.force_weight_fraction is not None:
        if weight_n is None or not weight_n > 0:
            raise ContactError(f"gap fusion with force_weight_fraction needs the robot's weight; got {weight_n}")
        off = max(off, fusion.force_weight_fraction * weight_n)
    force = np.clip((signal - off) / off, -fusion.clip, fusion.clip)
    gap_on = fusion.clip if fusion.gap_clip_on is None else fusion.gap_clip_on
    gap = np.clip((fusion.gap_mid_m - gap_m) / _gap_scale(fusion, gap_sigma_m), -fusion.clip, gap_on)
    evidence = force + gap
    if down is not None and down.any():
        evidence[down] = 2.0 * fusion.clip + fusion.switch_cost
    return viterbi_two_state(evidence, fusion.switch_cost), sigma, on, off


def _gap_scale(fusion: GapFusion, gap_sigma_m: FloatArray | None) -> float | FloatArray:
    """The gap evidence's scale: the fusion's, widened by the play's uncertainty with ``play_sigma``."""
    if not fusion.play_sigma:
        return fusion.gap_scale_m
    if gap_sigma_m is None:
        raise ContactError("gap fusion with play_sigma needs the gaps' play uncertainty (gap_sigma_m); "
                           "compute it with play_gap.gap_play_sigma")
    out: FloatArray = np.sqrt(fusion.gap_scale_m**2 + gap_sigma_m**2)
    return out


def remove_short(state: BoolArray, t_s: FloatArray, min_dwell_s: float,
                 min_gap_s: float | None = None) -> BoolArray:
    """Fill gaps shorter than ``min_gap_s`` (default ``min_dwell_s``), then drop contact
    episodes shorter than ``min_dwell_s``."""
    out = state.copy()
    for value in (False, True):
        limit = (min_dwell_s if min_gap_s is None else min_gap_s) if not value else min_dwell_s
        for j in range(out.shape[1]):
            col = out[:, j]
            edges = np.flatnonzero(np.diff(col.astype(np.int8))) + 1
            bounds = np.r_[0, edges, len(col)]
            for a, b in zip(bounds[:-1], bounds[1:], strict=True):
                inner = a > 0 and b < len(col)
                if inner and col[a] == value and t_s[b - 1] - t_s[a] < limit:
                    col[a:b] = not value
    return out


def lowpass(signal: FloatArray, t_s: FloatArray, cutoff_hz: float | None) -> FloatArray:
    """Zero-phase 2nd-order Butterworth low-pass along time (offline: no lag); None: copy."""
    if cutoff_hz is None:
        return signal.copy()
    fs = 1.0 / float(np.median(np.diff(t_s)))
    if not 0 < cutoff_hz < 0.5 * fs:
        raise ContactError(f"force filter cutoff {cutoff_hz} Hz must lie in (0, {0.5 * fs:.1f}) Hz")
    b, a = butter(2, cutoff_hz / (0.5 * fs))
    if len(signal) <= 3 * max(len(a), len(b)):
        return signal.copy()
    return filtfilt(b, a, signal, axis=0)


def thresholds(signal: FloatArray, config: HysteresisConfig) -> tuple[float, float, float]:
    """(sigma, on, off) for a signal under ``config``."""
    sigma = signal_noise_floor(signal)
    return sigma, max(config.k_on * sigma, config.f_on_n), max(config.k_off * sigma, config.f_off_n)


def contact_state(signal: FloatArray, t_s: FloatArray, config: HysteresisConfig) -> tuple[BoolArray, float, float, float]:
    """Per-link contact state (N, L) and the (sigma, on, off) thresholds used."""
    sigma, on, off = thresholds(signal, config)
    state = remove_short(hysteresis(signal, on, off), t_s, config.min_dwell_s, config.min_gap_s)
    return state, sigma, on, off


def events_table(state: BoolArray, t_s: FloatArray, fn_n: FloatArray, link_names: tuple[str, ...]) -> pd.DataFrame:
    """Onset and lift-off events: columns link, link_index, event ('onset'|'liftoff'), t_s, fn_n.

    An event's time is the first sample in the new state; a link in contact at the first
    sample has no onset (the log began in contact).
    """
    rows: list[tuple[str, int, str, float, float]] = []
    for j, name in enumerate(link_names):
        d = np.diff(state[:, j].astype(np.int8))
        for i in np.flatnonzero(d) + 1:
            rows.append((name, j, "onset" if d[i - 1] > 0 else "liftoff", float(t_s[i]), float(fn_n[i, j])))
    df = pd.DataFrame(rows, columns=["link", "link_index", "event", "t_s", "fn_n"])
    return df.sort_values(["t_s", "link_index"], kind="stable").reset_index(drop=True)


def onset_times(state: BoolArray, t_s: FloatArray) -> list[FloatArray]:
    """Onset instants per link (list of L arrays, s)."""
    return [t_s[np.flatnonzero(np.diff(state[:, j].astype(np.int8)) > 0) + 1] for j in range(state.shape[1])]


def duty_factors(state: BoolArray, t_s: FloatArray, period_s: float | None = None) -> tuple[FloatArray, pd.DataFrame]:
    """Duty factor per link (L,) over the whole log, and per gait cycle.

    Returns
    -------
    per_link : (L,) fraction of samples in contact.
    per_cycle : DataFrame with cycle, t_start_s, t_end_s, duty (mean over links) and one
        ``duty_XX`` column per link; empty without ``period_s``. Only whole cycles count.
    """
    per_link = state.mean(axis=0)
    if period_s is None or period_s <= 0:
        return per_link, pd.DataFrame(columns=["cycle", "t_start_s", "t_end_s", "duty"])
    t0 = float(t_s[0])
    dt = float(np.median(np.diff(t_s))) if len(t_s) > 1 else 0.0
    n_cycles = int(np.floor((t_s[-1] + dt - t0) / period_s + 1e-9))  # the last sample spans dt
    rows = []
    for c in range(n_cycles):
        sel = (t_s >= t0 + c * period_s) & (t_s < t0 + (c + 1) * period_s)
        if not sel.any():
            continue
        per = state[sel].mean(axis=0)
        rows.append({"cycle": c, "t_start_s": t0 + c * period_s, "t_end_s": t0 + (c + 1) * period_s,
                     "duty": float(per.mean()), **{f"duty_{j:02d}": float(v) for j, v in enumerate(per)}})
    return per_link, pd.DataFrame(rows)


def dominant_period_s(q_rad: FloatArray, t_s: FloatArray) -> float | None:
    """Gait period from the strongest common frequency of the joint angles (FFT), or None."""
    if len(t_s) < 16:
        return None
    dt = float(np.median(np.diff(t_s)))
    x = q_rad - q_rad.mean(axis=0)
    spec = (np.abs(np.fft.rfft(x, axis=0)) ** 2).sum(axis=1)
    freqs = np.fft.rfftfreq(len(x), dt)
    spec[freqs < 1.5 / (t_s[-1] - t_s[0])] = 0.0  # at least 1.5 cycles in the log
    if not np.any(spec > 0):
        return None
    return float(1.0 / freqs[int(np.argmax(spec))])
