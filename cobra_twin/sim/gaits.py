"""Gait library: each gait is a pure function of time to COBRA's 11 joint targets.

A gait knows nothing of PyBullet: ``targets(t_s)`` could as well stream goal positions to
the real robot's servos. Every snake gait here is a serpenoid (Hirose's curve as used by
Tesch et al., 2009, "Parameterized and scripted gaits for modular snake robots"): each
axis carries a travelling sine wave

    theta_k(t) = e(t) * (b_axis + A_axis * sin(2 pi f t - Omega k + phi_axis))

with ``k`` the 0-based joint index (joint_01 is k = 0, a pitch joint; pitch joints are
k = 0, 2, ..., 10 and yaw joints k = 1, 3, ..., 9, see ``CobraSpec.pitch_joint_indices``),
``Omega`` the spatial frequency in rad per module (the joints sit one module apart, so
neighbouring joints of one axis are ``2 Omega`` apart in phase), ``phi_pitch`` the phase
offset of the pitch wave against the yaw wave, ``b`` a constant bias (turning) and
``e(t)`` a C2 ramp from 0 to 1 over ``ramp_s`` so that the twin starts from the straight
pose without a jerk. The wave travels from head to tail as t grows. A still start
(``still_s``) holds every target at exactly zero (the robot lying straight and still)
before the ramp begins; ``t`` above is then counted from the end of the still part, so the
gait's phase and its ramp start at ``still_s``.

Targets are always inside the spec's +-70 deg: a parameter set whose amplitude plus bias
exceeds it is clipped at the limit (flat-topped wave), and the gait says so through
``saturates``. After the ramp every serpenoid gait is periodic with period ``1 / freq_hz``.

Parameter choices (the paper, "Simulations", gives the gaits' stride period, 2 s, but
not their amplitudes or spatial frequency; "Experiments" gives the field gaits' amplitudes):

- ``gait1`` / ``gait2``: the paper's field sidewinding gaits, 40 deg yaw / 20 deg pitch and
  60 deg / 30 deg, at 0.2-0.4 Hz (default 0.3 Hz). Spatial frequency and phase offset
  are not in the paper; ``SIDEWINDING_OMEGA_RAD`` and ``SIDEWINDING_PHASE_RAD`` below,
  shared with ``sidewinding``, are the values tuned on the twin (see ``benchmarks/paper_table.py``):
  at 45 deg per module (1.5 spatial waves on the 12 modules) the body keeps two to three
  ground patches (duty ~0.34, the paper's 0.325) and moderate amplitudes reach the paper's
  0.23 m/s at its 2 s stride; 30 deg per module (one wave) moves faster (0.38 m/s at
  40/20) but saturates the 10 N m servos, 60 deg (two waves) halves the speed. A quarter
  period of offset is the classic sidewinding phase (Tesch et al.); 60 deg changed little.
- ``sidewinding``, ``vertical_undulation``, ``lateral_rolling``: the simulated gaits of the
  paper's table at its 2 s stride (0.5 Hz); amplitudes tuned on the twin so that speed and
  power land near the paper's figures, each default documented at its factory.
- ``hex_ring``: not a wave but a posture: the six pitch joints at 60 deg and the yaw
  joints straight give a regular hexagon (6 x 60 deg = 360 deg) whose sides are two
  modules long (the latch joins the head's front to the tail's rear mid-side), perimeter
  1.7 m at the joint axes; ``latched`` tells the twin to close the head-tail latch. The
  ring rolls on its shells' flat faces, 4 cm outside the joint axes, so without slip it
  advances the perimeter of the shells' hull per turn, 1.7 m + 6 x 0.04 m = 1.94 m.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace
from typing import Any, Protocol, TypeVar, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cobra_twin.errors import ConfigError
from cobra_twin.model.spec import COBRA, CobraSpec

# --- tuned defaults (rad, Hz, s); why each value is what it is is said at its factory ---
SIDEWINDING_OMEGA_RAD = math.radians(45.0)  # 8 modules per spatial wave: 1.5 waves on the body
SIDEWINDING_PHASE_RAD = math.pi / 2.0  # pitch wave a quarter period ahead of the yaw wave
PAPER_STRIDE_FREQ_HZ = 0.5  # the paper's simulated gaits: 2 s stride
FIELD_FREQ_HZ = 0.3  # middle of the field gaits' 0.2-0.4 Hz
DEFAULT_RAMP_S = 2.0


@runtime_checkable
class Gait(Protocol):
    """What the twin (or a real robot driver) needs from a gait.

    Attributes
    ----------
    name : registry name (``gait1``, ``hex_ring``, ...).
    freq_hz : temporal frequency; 0 for a static posture (``hex_ring``).
    latched : True when the twin must close the head-tail latch.

    The attributes are read-only properties so that frozen dataclasses satisfy the protocol.
    """

    @property
    def name(self) -> str: ...

    @property
    def freq_hz(self) -> float: ...

    @property
    def latched(self) -> bool: ...

    def targets(self, t_s: ArrayLike) -> NDArray[np.float64]:
        """Joint goal positions, shape (N, n_joints), rad, for times ``t_s`` (N,) in s."""
        ...


def smooth_ramp(t_s: NDArray[np.float64], ramp_s: float) -> NDArray[np.float64]:
    """C2 ramp 0 -> 1 (quintic smootherstep) over ``[0, ramp_s]``; 0 before, 1 after.

    Zero first and second derivative at both ends, so targets start with zero velocity
    and acceleration. ``ramp_s == 0`` gives a step at t = 0.
    """
    if ramp_s <= 0.0:
        return (t_s >= 0.0).astype(np.float64)
    x = np.clip(t_s, 0.0, ramp_s) / ramp_s  # clip first: no overflow for a tiny ramp
    return x * x * x * (x * (6.0 * x - 15.0) + 10.0)


def _as_times(t_s: ArrayLike) -> NDArray[np.float64]:
    t = np.atleast_1d(np.asarray(t_s, dtype=np.float64))
    if t.ndim != 1:
        raise ConfigError(f"t_s must be a 1-D array of times in s, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ConfigError("t_s contains non-finite times; give finite seconds since start")
    return t


def _check_finite(name: str, value: float, *, positive: bool = False, nonneg: bool = False) -> None:
    if not math.isfinite(value):
        raise ConfigError(f"gait parameter {name}={value} is not finite")
    if positive and value <= 0.0:
        raise ConfigError(f"gait parameter {name}={value} must be > 0")
    if nonneg and value < 0.0:
        raise ConfigError(f"gait parameter {name}={value} must be >= 0")


@dataclass(frozen=True)
class SerpenoidGait:
    """Two travelling sine waves, one on the yaw joints and one on the pitch joints.

    Sidewinding (both waves, phase offset ~90 deg), lateral undulation (yaw wave only,
    yaw bias turns), vertical undulation (pitch wave only) and lateral rolling (equal
    amplitudes, zero spatial frequency, 90 deg offset: the bending plane spins about the
    body axis) are all this one function with other parameters.

    Parameters
    ----------
    name : registry name recorded with the run.
    freq_hz : temporal frequency f, Hz (> 0); period 1/f.
    amp_yaw_rad, amp_pitch_rad : wave amplitudes per joint, rad (>= 0).
    spatial_freq_rad : Omega, phase lag per module along the body, rad.
    phase_offset_rad : phase of the pitch wave relative to the yaw wave, rad.
    bias_yaw_rad, bias_pitch_rad : constant offsets, rad (a yaw bias turns the snake).
    ramp_s : duration of the start-up ramp, s (>= 0).
    still_s : still start, s (>= 0): targets are exactly 0 for ``t < still_s``; the ramp and
        the wave's phase start at ``t = still_s``.
    spec : the robot (joint axes and limit).
    """

    name: str
    freq_hz: float
    amp_yaw_rad: float
    amp_pitch_rad: float
    spatial_freq_rad: float
    phase_offset_rad: float
    bias_yaw_rad: float = 0.0
    bias_pitch_rad: float = 0.0
    ramp_s: float = DEFAULT_RAMP_S
    still_s: float = 0.0
    spec: CobraSpec = field(default=COBRA, repr=False, compare=False)
    latched: bool = False

    def __post_init__(self) -> None:
        _check_finite("freq_hz", self.freq_hz, positive=True)
        _check_finite("amp_yaw_rad", self.amp_yaw_rad, nonneg=True)
        _check_finite("amp_pitch_rad", self.amp_pitch_rad, nonneg=True)
        for name in ("spatial_freq_rad", "phase_offset_rad", "bias_yaw_rad", "bias_pitch_rad"):
            _check_finite(name, float(getattr(self, name)))
        _check_finite("ramp_s", self.ramp_s, nonneg=True)
        _check_finite("still_s", self.still_s, nonneg=True)

    @property
    def period_s(self) -> float:
        return 1.0 / self.freq_hz

    @property
    def saturates(self) -> bool:
        """True when amplitude + |bias| exceeds the joint limit on either axis: the
        targets are then clipped at +-limit (the wave's crests are cut flat)."""
        lim = self.spec.joint_limit_rad
        return (
            self.amp_yaw_rad + abs(self.bias_yaw_rad) > lim
            or self.amp_pitch_rad + abs(self.bias_pitch_rad) > lim
        )

    def targets(self, t_s: ArrayLike) -> NDArray[np.float64]:
        """Joint goal positions, shape (N, n_joints), rad, within +-joint limit.

        Parameters
        ----------
        t_s : (N,) times in s since the gait started; times before ``still_s`` (negative
            ones included) give the straight pose.
        """
        t = _as_times(t_s) - self.still_s
        n = self.spec.n_joints
        k = np.arange(n, dtype=np.float64)
        is_pitch = np.zeros(n, dtype=bool)
        is_pitch[list(self.spec.pitch_joint_indices())] = True
        amp = np.where(is_pitch, self.amp_pitch_rad, self.amp_yaw_rad)
        bias = np.where(is_pitch, self.bias_pitch_rad, self.bias_yaw_rad)
        phi = np.where(is_pitch, self.phase_offset_rad, 0.0)
        phase = 2.0 * math.pi * self.freq_hz * t[:, None] - self.spatial_freq_rad * k[None, :]
        q = bias[None, :] + amp[None, :] * np.sin(phase + phi[None, :])
        q = q * smooth_ramp(t, self.ramp_s)[:, None]
        lim = self.spec.joint_limit_rad
        clipped: NDArray[np.float64] = np.clip(q, -lim, lim)
        return clipped

    def describe(self) -> dict[str, float | str | bool]:
        """Parameters in the units of the field-log metadata (deg, Hz), for trial records."""
        return {
            "gait": self.name,
            "freq_hz": self.freq_hz,
            "amp_yaw_deg": math.degrees(self.amp_yaw_rad),
            "amp_pitch_deg": math.degrees(self.amp_pitch_rad),
            "spatial_freq_deg": math.degrees(self.spatial_freq_rad),
            "phase_offset_deg": math.degrees(self.phase_offset_rad),
            "bias_yaw_deg": math.degrees(self.bias_yaw_rad),
            "bias_pitch_deg": math.degrees(self.bias_pitch_rad),
            "ramp_s": self.ramp_s,
            "still_s": self.still_s,
            "latched": self.latched,
            "saturates": self.saturates,
        }


@dataclass(frozen=True)
class HexRingGait:
    """The hex-ring posture: pitch joints at the hexagon's corners, yaw joints straight.

    Targets ramp from the straight pose to ``corner_rad`` on every pitch joint over
    ``ramp_s`` and then hold: the ring itself is passive, as in the paper ("In this work,
    the tumbling structure is passive"). ``latched`` asks the twin to close the latch.

    Parameters
    ----------
    corner_rad : pitch angle at each corner, rad; 2 pi / n_pitch (60 deg for COBRA's six
        pitch joints) closes a regular hexagon.
    direction : +1 or -1, the sign of the pitch bend. +1: each joint bends its tail-side
        link toward the link's +z (up when the snake lies flat), so the flat undersides
        face out of the ring and carry it as it rolls.
    ramp_s : time to fold from straight into the ring, s.
    """

    name: str = "hex_ring"
    corner_rad: float = math.pi / 3.0
    direction: int = 1
    ramp_s: float = DEFAULT_RAMP_S
    spec: CobraSpec = field(default=COBRA, repr=False, compare=False)
    freq_hz: float = 0.0  # a posture: no gait cycle (roll cycles are counted by metrics)
    latched: bool = True

    def __post_init__(self) -> None:
        _check_finite("corner_rad", self.corner_rad)
        _check_finite("ramp_s", self.ramp_s, nonneg=True)
        if self.direction not in (1, -1):
            raise ConfigError(f"hex_ring direction={self.direction}; give +1 or -1")
        if self.freq_hz != 0.0:
            raise ConfigError("hex_ring is a static posture; its freq_hz is 0")

    @property
    def saturates(self) -> bool:
        return abs(self.corner_rad) > self.spec.joint_limit_rad

    def targets(self, t_s: ArrayLike) -> NDArray[np.float64]:
        """Joint goal positions, shape (N, n_joints), rad: the fold ramp, then the ring."""
        t = _as_times(t_s)
        q = np.zeros((t.size, self.spec.n_joints), dtype=np.float64)
        corner = self.direction * self.corner_rad * smooth_ramp(t, self.ramp_s)
        q[:, list(self.spec.pitch_joint_indices())] = corner[:, None]
        lim = self.spec.joint_limit_rad
        clipped: NDArray[np.float64] = np.clip(q, -lim, lim)
        return clipped

    def describe(self) -> dict[str, float | str | bool]:
        return {
            "gait": self.name,
            "freq_hz": 0.0,
            "corner_deg": math.degrees(self.corner_rad),
            "direction": float(self.direction),
            "ramp_s": self.ramp_s,
            "latched": True,
            "saturates": self.saturates,
        }


# ----------------------------------------------------------------------------- factories


def _sidewinder(name: str, freq_hz: float, yaw_deg: float, pitch_deg: float,
                params: dict[str, Any]) -> SerpenoidGait:
    """A sidewinding serpenoid (45 deg per module, pitch 90 deg ahead) with ``params`` on top."""
    base = dict(
        name=name, freq_hz=freq_hz,
        amp_yaw_rad=math.radians(yaw_deg), amp_pitch_rad=math.radians(pitch_deg),
        spatial_freq_rad=SIDEWINDING_OMEGA_RAD, phase_offset_rad=SIDEWINDING_PHASE_RAD,
    )  # fmt: skip
    return _build(SerpenoidGait, base, params)


def gait1(**params: Any) -> SerpenoidGait:
    """The paper's field Gait 1: sidewinding, 40 deg yaw / 20 deg pitch, 0.3 Hz default."""
    return _sidewinder("gait1", FIELD_FREQ_HZ, 40.0, 20.0, params)


def gait2(**params: Any) -> SerpenoidGait:
    """The paper's field Gait 2: sidewinding, 60 deg yaw / 30 deg pitch, 0.3 Hz default."""
    return _sidewinder("gait2", FIELD_FREQ_HZ, 60.0, 30.0, params)


def sidewinding(**params: Any) -> SerpenoidGait:
    """Sidewinding at the paper's simulated 2 s stride.

    Defaults: 55 deg yaw / 30 deg pitch, 45 deg per module, pitch 90 deg ahead, 0.5 Hz.
    Tuned on the twin's rigid ground (seed 0, 16 s runs, twin at commit 0249819):
    0.247 m/s, duty 0.28, 18.1 W mean |tau dq| against the paper's 0.23 m/s, 0.325,
    22.6 W. The sweep around it: 60/30 0.244 m/s, 20.3 W; 40/20 0.194 m/s, 13.4 W; 40/20
    at 30 deg per module 0.373 m/s, 21.0 W; at 60 deg per module 0.104 m/s, 10.1 W; 55/30
    with a 60 deg phase offset 0.242 m/s, 21.4 W. Over all of these the electrical cost of
    transport stays at 24-35 J/kg/m (see ``benchmarks/paper_table.py``).
    """
    return _sidewinder("sidewinding", PAPER_STRIDE_FREQ_HZ, 55.0, 30.0, params)


def lateral_undulation(*, turn_bias_rad: float = 0.0, **params: Any) -> SerpenoidGait:
    """Lateral undulation: a yaw wave only; ``turn_bias_rad`` on every yaw joint turns.

    Defaults: 40 deg yaw amplitude, 45 deg per module (1.5 waves on the body), 0.5 Hz.
    A positive bias curves the body (and the path) toward positive yaw.
    """
    base = dict(
        name="lateral_undulation", freq_hz=PAPER_STRIDE_FREQ_HZ,
        amp_yaw_rad=math.radians(40.0), amp_pitch_rad=0.0,
        spatial_freq_rad=math.radians(45.0), phase_offset_rad=0.0, bias_yaw_rad=turn_bias_rad,
    )  # fmt: skip
    return _build(SerpenoidGait, base, params)


def vertical_undulation(**params: Any) -> SerpenoidGait:
    """Vertical undulation (the paper's "worm"): a pitch wave only, 2 s stride.

    Defaults: 25 deg pitch amplitude, 60 deg per module (one wave per 6 modules: two
    humps on the body), 0.5 Hz. Tuned on the twin's rigid ground: 0.029 m/s and 6.3 W
    against the paper's 0.028 m/s and 4.5 W (30 deg: 0.037 m/s, 8.4 W). The duty factor
    is 0.34, not the paper's 0.21: the twin's humps keep three patches down.
    """
    base = dict(
        name="vertical_undulation", freq_hz=PAPER_STRIDE_FREQ_HZ,
        amp_yaw_rad=0.0, amp_pitch_rad=math.radians(25.0),
        spatial_freq_rad=math.radians(60.0), phase_offset_rad=0.0,
    )  # fmt: skip
    return _build(SerpenoidGait, base, params)


def lateral_rolling(**params: Any) -> SerpenoidGait:
    """Lateral rolling: equal yaw and pitch amplitudes, pitch a quarter period ahead, so
    the body's bending plane turns about the body axis once per cycle and the body rolls
    sideways. With Omega = 0 the body is one flat arc; a small Omega twists it into a
    shallow helix that lifts parts of the body between its contacts. 2 s stride.

    Defaults: 20 deg per joint, 15 deg per module, 0.5 Hz. Tuned on the twin's rigid
    ground: 0.172 m/s and 13.0 W against the paper's 0.18 m/s and 12.93 W. Omega = 0
    (the pure arc) rolls at 0.155 m/s with all links down (duty 1.0) on 4.9 W, below half
    the paper's power; with the helix the duty factor is 0.31, not the paper's 0.81.
    """
    base = dict(
        name="lateral_rolling", freq_hz=PAPER_STRIDE_FREQ_HZ,
        amp_yaw_rad=math.radians(20.0), amp_pitch_rad=math.radians(20.0),
        spatial_freq_rad=math.radians(15.0), phase_offset_rad=math.pi / 2.0,
    )  # fmt: skip
    return _build(SerpenoidGait, base, params)


def hex_ring(**params: Any) -> HexRingGait:
    """The hex-ring posture (60 deg at each of the six pitch joints), latched."""
    return _build(HexRingGait, {}, params)


GaitFactory = Callable[..., Gait]

GAITS: dict[str, GaitFactory] = {
    "gait1": gait1,
    "gait2": gait2,
    "sidewinding": sidewinding,
    "lateral_undulation": lateral_undulation,
    "vertical_undulation": vertical_undulation,
    "lateral_rolling": lateral_rolling,
    "hex_ring": hex_ring,
}
"""Gait name -> factory taking keyword parameters (see ``make_gait``)."""


def make_gait(name: str, **params: Any) -> Gait:
    """Build a gait from the registry.

    Parameters are the gait's field names in SI units (``freq_hz``, ``amp_yaw_rad``,
    ``spatial_freq_rad``, ``ramp_s``, ``spec``, ...); any ``*_rad`` parameter may be given
    in degrees as ``*_deg`` instead (``amp_yaw_deg=40``). ``lateral_undulation`` also takes
    ``turn_bias_rad`` / ``turn_bias_deg``.

    Raises
    ------
    ConfigError : unknown gait name, unknown parameter, or a value out of range.
    """
    try:
        factory = GAITS[name]
    except KeyError:
        raise ConfigError(f"unknown gait {name!r}; choose one of {', '.join(GAITS)}") from None
    return factory(**_degrees_to_radians(params))


def _degrees_to_radians(params: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in params.items():
        if key.endswith("_deg"):
            rad_key = key[: -len("_deg")] + "_rad"
            if rad_key in params:
                raise ConfigError(f"give {key} or {rad_key}, not both")
            out[rad_key] = math.radians(float(value))
        else:
            out[key] = value
    return out


_G = TypeVar("_G", SerpenoidGait, HexRingGait)


def _build(cls: type[_G], base: dict[str, Any], params: dict[str, Any]) -> _G:
    allowed = {f.name for f in fields(cls)} - {"latched"}
    unknown = sorted(set(params) - allowed)
    if unknown:
        raise ConfigError(
            f"unknown parameter(s) {', '.join(unknown)} for gait {base.get('name', cls.__name__)!r}; "
            f"allowed: {', '.join(sorted(allowed))} (angles also as *_deg)"
        )
    try:
        return cls(**{**base, **params})
    except TypeError as err:  # wrong value types reach the dataclass
        raise ConfigError(f"bad gait parameters {params}: {err}") from err


def with_params(gait: Gait, **params: Any) -> Gait:
    """A copy of ``gait`` with some parameters replaced (same units as ``make_gait``).

    Raises
    ------
    ConfigError : a parameter the gait does not have, or a value out of range.
    """
    try:
        return replace(gait, **_degrees_to_radians(params))  # type: ignore[type-var]
    except TypeError as err:
        raise ConfigError(f"gait {gait.name!r} has no parameter among {sorted(params)}: {err}") from err
