"""The hardware stand-in: a perturbed twin, so that synthetic logs are not the nominal model.

A synthetic trial runs its gait through this stand-in, never through the nominal twin the
replay will use. Every perturbation is a parameter of :class:`HardwareConfig` with a
default and is drawn from its own seed:

- **servo backlash** (the paper, "Experiments": "up to 10 deg of servo backlash"): per-joint
  play drawn uniformly in ``[backlash_min_deg, backlash_max_deg]``;
- **joint compliance** (3-D-printed housings): a torsion spring ``compliance_nm_per_rad``
  (spread per joint) in series with the play;
- **per-joint friction**: the gear's Coulomb and viscous friction, log-normal spread around
  the servo model's nominal values;
- **servo lag**: goals written on the bus at ``command_rate_hz`` (zero-order hold), a bus
  and firmware delay ``lag_s``, and a first-order goal filter ``lag_tau_s``;
- **latch offset**: pose error of the head-tail latch (for latched gaits);
- **mass and friction spread across modules**: per-module mass factor and per-link
  ground-friction factor.

The servo is modelled at its output shaft, where the Dynamixel's absolute encoder sits:
the PID (the paper's gains) drives the shaft, which has the reflected rotor inertia and the
gear friction; the link sits behind the play and the compliance. So the encoder reads the
SHAFT angle, and the true link angle differs from it by the slack plus the spring
deflection (the systematic misalignment the paper reports), and the motor current carries
the PID torque (friction and shaft acceleration included), not the torque the link feels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from cobra_twin.errors import ConfigError
from cobra_twin.model.servo import ServoModel, ServoParams
from cobra_twin.model.spec import COBRA, CobraSpec, PidGains


@dataclass(frozen=True)
class HardwareConfig:
    """Perturbations of the hardware stand-in (each with a default; all drawn from ``seed``).

    Attributes
    ----------
    backlash_min_deg, backlash_max_deg : total play per joint, drawn U(min, max), deg.
    compliance_nm_per_rad : nominal torsional stiffness of a joint's housing, N m/rad.
    compliance_spread : relative std of the stiffness across joints.
    coupling_damping_nm_s_per_rad : damping of the housing spring, N m s/rad.
    friction_spread : relative std (log-normal) of each joint's gear friction.
    coulomb_nm, viscous_nm_s_per_rad : nominal gear friction at the output (servo model's).
    rotor_inertia_kgm2 : reflected rotor + gear inertia at the output shaft, kg m^2
        (a ~1e-7 kg m^2 coreless rotor times 272.5^2).
    lag_s : bus + firmware delay of a goal position, s.
    lag_tau_s : first-order goal filter time constant, s.
    command_rate_hz : rate the goals are written on the bus (0: every physics step).
    latch_offset_m, latch_offset_deg : std of the latch pose error (per axis), m / deg.
    mass_spread : relative std of the module masses (electronics, cables, glue).
    ground_friction_spread : relative std of each shell's ground friction (wear).
    tau_limit_nm : servo torque saturation (the spec's peak, 10 N m).
    seed : seed of every draw above.
    mass_scale : every module's mass times this (a heavier or lighter build), before the spread.
    flat_bottom_cut_m : the shell's flat underside (``CobraSpec.flat_bottom_cut_m``); None
        keeps the spec's. A small cut (0.5 mm) is the round shell the twin can make.
    """

    backlash_min_deg: float = 2.0
    backlash_max_deg: float = 10.0
    compliance_nm_per_rad: float = 150.0
    compliance_spread: float = 0.2
    coupling_damping_nm_s_per_rad: float = 0.5
    friction_spread: float = 0.3
    coulomb_nm: float = 0.15
    viscous_nm_s_per_rad: float = 0.05
    rotor_inertia_kgm2: float = 5.0e-3
    lag_s: float = 0.008
    lag_tau_s: float = 0.015
    command_rate_hz: float = 100.0
    latch_offset_m: float = 0.002
    latch_offset_deg: float = 1.5
    mass_spread: float = 0.03
    ground_friction_spread: float = 0.1
    tau_limit_nm: float = COBRA.tau_peak_nm
    seed: int = 0
    mass_scale: float = 1.0
    flat_bottom_cut_m: float | None = None

    def __post_init__(self) -> None:
        if not 0.0 <= self.backlash_min_deg <= self.backlash_max_deg <= 20.0:
            raise ConfigError(f"backlash range [{self.backlash_min_deg}, {self.backlash_max_deg}] deg must satisfy "
                              "0 <= min <= max <= 20 (the paper reports up to 10 deg)")
        for name in ("compliance_nm_per_rad", "rotor_inertia_kgm2", "tau_limit_nm", "mass_scale"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"hardware {name} must be > 0, got {getattr(self, name)}")
        for name in ("compliance_spread", "coupling_damping_nm_s_per_rad", "friction_spread", "coulomb_nm",
                     "viscous_nm_s_per_rad", "lag_s", "lag_tau_s", "command_rate_hz", "latch_offset_m",
                     "latch_offset_deg", "mass_spread", "ground_friction_spread"):
            if getattr(self, name) < 0:
                raise ConfigError(f"hardware {name} must be >= 0, got {getattr(self, name)}")

    @classmethod
    def nominal(cls) -> HardwareConfig:
        """No play, no lag, no spread, a stiff joint (1000 N m/rad: stiffer would need a smaller
        time step than 1 ms with the shaft inertia); for comparisons."""
        return cls(backlash_min_deg=0.0, backlash_max_deg=0.0, compliance_nm_per_rad=1.0e3, compliance_spread=0.0,
                   coupling_damping_nm_s_per_rad=0.0, friction_spread=0.0, lag_s=0.0, lag_tau_s=0.0,
                   command_rate_hz=0.0, latch_offset_m=0.0, latch_offset_deg=0.0, mass_spread=0.0,
                   ground_friction_spread=0.0)


class HardwareDraw(NamedTuple):
    """The drawn perturbations of one robot (per joint (J,), per module (M,))."""

    backlash_rad: NDArray[np.float64]
    stiffness_nm_per_rad: NDArray[np.float64]
    coulomb_nm: NDArray[np.float64]
    viscous_nm_s_per_rad: NDArray[np.float64]
    mass_factor: NDArray[np.float64]
    ground_mu_factor: NDArray[np.float64]
    latch_offset_xyz_m: tuple[float, float, float]
    latch_offset_rpy_rad: tuple[float, float, float]

    def as_dict(self) -> dict[str, list[float]]:
        """Plain lists, for a trial's manifest."""
        return {k: [float(x) for x in np.atleast_1d(v)] for k, v in self._asdict().items()}


def draw_hardware(config: HardwareConfig, spec: CobraSpec = COBRA) -> HardwareDraw:
    """Draw one robot's perturbations from ``config.seed``."""
    rng = np.random.default_rng(config.seed)
    j, m = spec.n_joints, spec.n_modules
    backlash = np.radians(rng.uniform(config.backlash_min_deg, config.backlash_max_deg, j))
    stiff = config.compliance_nm_per_rad * np.maximum(1.0 + config.compliance_spread * rng.standard_normal(j), 0.3)
    fric = np.exp(config.friction_spread * rng.standard_normal((2, j)) - 0.5 * config.friction_spread**2)
    mass = np.maximum(1.0 + config.mass_spread * rng.standard_normal(m), 0.5)
    mu = np.maximum(1.0 + config.ground_friction_spread * rng.standard_normal(m), 0.2)
    xyz = tuple(float(v) for v in rng.normal(0.0, config.latch_offset_m, 3))
    rpy = tuple(float(v) for v in np.radians(rng.normal(0.0, config.latch_offset_deg, 3)))
    return HardwareDraw(backlash, stiff, config.coulomb_nm * fric[0], config.viscous_nm_s_per_rad * fric[1],
                        mass, mu, xyz, rpy)  # type: ignore[arg-type]


class ServoLog(NamedTuple):
    """Per physics step record of the perturbed servos, (N, J) arrays.

    ``shaft_rad`` / ``shaft_radps``: encoder-side angle and rate; ``motor_torque_nm``: the
    PID torque the motor makes (kt i); ``joint_torque_nm``: what the link feels;
    ``goal_rad``: the goal after bus hold, delay and filter.
    """

    shaft_rad: NDArray[np.float64]
    shaft_radps: NDArray[np.float64]
    motor_torque_nm: NDArray[np.float64]
    joint_torque_nm: NDArray[np.float64]
    goal_rad: NDArray[np.float64]


def _smooth_deadzone(x: NDArray[np.float64], half: NDArray[np.float64], eps: float = 1e-3) -> NDArray[np.float64]:
    """x minus the play: 0 inside +-half, x -+ half outside, rounded over ``eps`` rad."""
    return 0.5 * (np.sqrt((x - half) ** 2 + eps**2) - np.sqrt((x + half) ** 2 + eps**2)) + x


@dataclass
class PerturbedServo:
    """A ``ServoEmulator`` with bus lag, a shaft with inertia and friction, play and compliance.

    Per step (``dt``): the goal goes through a zero-order hold at ``command_rate_hz``, a delay
    and a first-order filter; the PID (the paper's gains, on the shaft angle the encoder
    reads) gives the motor torque, saturated at ``tau_limit_nm``; the shaft moves under
    motor torque minus friction minus the coupling torque (PD part implicit, so the stiff
    Kd / J pole is stable at 1 kHz); the coupling torque is
    ``k * deadzone(shaft - q, play / 2) + c * (shaft_rate - dq)`` (damping only in
    contact), and it is what the twin applies to the link. Every step is logged.

    Mutable by design: this is the stateful plug-in object the twin drives.
    """

    config: HardwareConfig
    draw: HardwareDraw
    gains: PidGains = field(default_factory=PidGains)
    dq_eps_radps: float = 0.02
    _log: list[tuple[NDArray[np.float64], ...]] = field(default_factory=list, init=False, repr=False)

    def reset(self, n_joints: int, dt_s: float, rng: np.random.Generator) -> None:
        if n_joints != self.draw.backlash_rad.size:
            raise ConfigError(f"perturbed servo drawn for {self.draw.backlash_rad.size} joints, twin has {n_joints}")
        cfg = self.config
        self._dt = float(dt_s)
        self._n = n_joints
        self._step = 0
        self._hold_every = max(1, int(round(1.0 / (cfg.command_rate_hz * dt_s)))) if cfg.command_rate_hz > 0 else 1
        self._delay = int(round(cfg.lag_s / dt_s))
        self._alpha = 1.0 if cfg.lag_tau_s <= 0 else 1.0 - math.exp(-dt_s / cfg.lag_tau_s)
        self._queue: list[NDArray[np.float64]] = []
        self._held: NDArray[np.float64] | None = None
        self._goal: NDArray[np.float64] | None = None
        self._shaft: NDArray[np.float64] | None = None  # set from the first joint reading
        self._rate = np.zeros(n_joints)
        self._integral = np.zeros(n_joints)
        self._i_max = cfg.tau_limit_nm / self.gains.ki if self.gains.ki > 0 else np.inf
        self._log = []

    def _lagged_goal(self, qcmd: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        if self._step % self._hold_every == 0 or self._held is None:
            self._held = qcmd.copy()
        self._queue.append(self._held)
        delayed = self._queue.pop(0) if len(self._queue) > self._delay else self._queue[0]
        prev = delayed if self._goal is None else self._goal
        goal = prev + self._alpha * (delayed - prev)
        self._goal = goal
        return goal, (goal - prev) / self._dt

    def torque_nm(self, qcmd_rad: NDArray[np.float64], dqcmd_radps: NDArray[np.float64],
                  q_rad: NDArray[np.float64], dq_radps: NDArray[np.float64]) -> NDArray[np.float64]:
        cfg, g, d, dt = self.config, self.gains, self.draw, self._dt
        if self._shaft is None:
            self._shaft = q_rad.copy()  # the robot is assembled at rest, play centred
        goal, dgoal = self._lagged_goal(qcmd_rad)
        shaft, rate = self._shaft, self._rate
        slack = _smooth_deadzone(shaft - q_rad, 0.5 * d.backlash_rad)
        engaged = np.abs(shaft - q_rad) > 0.5 * d.backlash_rad
        coupling = d.stiffness_nm_per_rad * slack + np.where(
            engaged, cfg.coupling_damping_nm_s_per_rad * (rate - dq_radps), 0.0)
        th = np.tanh(rate / self.dq_eps_radps)
        fric = d.coulomb_nm * th + d.viscous_nm_s_per_rad * rate
        dfric = d.coulomb_nm / self.dq_eps_radps * (1.0 - th * th) + d.viscous_nm_s_per_rad
        err = goal - shaft
        integ = np.clip(self._integral + err * dt, -self._i_max, self._i_max)
        J = cfg.rotor_inertia_kgm2
        # implicit in the PD and the friction slope (the Kd / J pole is far beyond 1 kHz):
        # rate' = rate + dt/J (tau(rate') - fric(rate') - coupling), tau(rate') using
        # err' = err - dt rate' and the derivative at rate'; linear in delta = rate' - rate
        base = g.kp * (err - dt * rate) + g.kd * (dgoal - rate) + g.ki * integ
        gain_pd = g.kd + dt * g.kp
        delta_free = dt / J * (base - fric - coupling) / (1.0 + dt / J * (gain_pd + dfric))
        tau_free = base - gain_pd * delta_free
        # saturation decided on the torque at the END of the step: where the implicit PD
        # torque exceeds the limit, the motor gives the limit and only friction stays
        # implicit. (Deciding it on the torque at the start of the step, as an explicit
        # step would, lets the 6000/s Kd / J pole overshoot: the shaft then chattered
        # at 1 kHz between +-10 N m, and the current sensor saw that, not the load.)
        sat = np.abs(tau_free) > cfg.tau_limit_nm
        tau_sat = np.sign(tau_free) * cfg.tau_limit_nm
        delta_sat = dt / J * (tau_sat - fric - coupling) / (1.0 + dt / J * dfric)
        delta = np.where(sat, delta_sat, delta_free)
        new_rate = rate + delta
        # the motor torque of the implicit step (what the current sensor sees)
        tau_m = np.where(sat, tau_sat, tau_free)
        self._rate = new_rate
        self._shaft = shaft + dt * new_rate
        self._integral = integ
        self._step += 1
        self._log.append((shaft, rate, tau_m, coupling, goal))
        return coupling

    def log(self) -> ServoLog:
        """The record of every step so far (after a run: one row per physics step)."""
        if not self._log:
            raise ConfigError("perturbed servo: no steps logged; run the twin first")
        cols = [np.array(c) for c in zip(*self._log)]
        return ServoLog(*cols)


class HardwareStandIn(NamedTuple):
    """What the twin needs to play the hardware: spec, servo, friction, latch, servo params."""

    spec: CobraSpec
    servo: PerturbedServo
    servo_params: ServoParams
    link_mu_scale: tuple[float, ...]
    latch_offset_xyz_m: tuple[float, float, float]
    latch_offset_rpy_rad: tuple[float, float, float]
    draw: HardwareDraw

    @property
    def servo_model(self) -> ServoModel:
        """The hardware's servo model (its friction) for current and power."""
        return ServoModel(self.servo_params)


def make_hardware(config: HardwareConfig, spec: CobraSpec = COBRA) -> HardwareStandIn:
    """Draw a robot from ``config`` and build its stand-in parts (a fresh servo each call)."""
    d = draw_hardware(config, spec)
    if config.flat_bottom_cut_m is not None:
        spec = replace(spec, flat_bottom_cut_m=config.flat_bottom_cut_m)
    hw_spec = spec.with_masses(tuple(np.asarray(spec.module_masses_kg) * config.mass_scale * d.mass_factor))
    params = ServoParams(n_joints=spec.n_joints, coulomb_nm=d.coulomb_nm, viscous_nm_s_per_rad=d.viscous_nm_s_per_rad)
    servo = PerturbedServo(config, d, gains=spec.pid, dq_eps_radps=params.dq_eps_radps)
    return HardwareStandIn(hw_spec, servo, params, tuple(float(x) for x in d.ground_mu_factor),
                           d.latch_offset_xyz_m, d.latch_offset_rpy_rad, d)
