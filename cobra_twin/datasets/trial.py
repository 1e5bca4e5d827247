"""One synthetic field trial: a gait through the hardware stand-in, then every sensor.

``generate_trial(config)`` runs the perturbed twin (``hardware``), turns its truth into the
streams the robot's drivers log (``sensors``), renders the stereo pair lazily (``render``),
and returns a :class:`~cobra_twin.datasets.recording.TrialRecording` with the ground truth
beside the sensors. Writing is the writers' job (``mcap_writer``, ``bag_export``); images are
rendered while they write, one pair at a time.

Seeds: one trial seed spawns independent child seeds (``np.random.SeedSequence``) for the
start pose, per-trial ground friction, IMU, encoders/current, battery, mocap, image noise,
scene and a campaign's draw of the friction asymmetry (:func:`draw_friction_asymmetry`).
The robot (``HardwareConfig.seed``) is a separate seed: a campaign uses one robot for all of
its trials, as a lab does.

Turning (``TrialConfig.friction_asymmetry`` = a; measured 2026-12-17 on the twin's link
truth with :func:`cobra_twin.datasets.groundtruth.heading_change_per_cycle_deg`: robot
``HardwareConfig()`` (seed 0), trial seeds 1 and 2, ``run_hardware`` of 2 s ramp + 4 cycles,
the mean over cycles 2-4; deg per gait cycle, + counter-clockwise from above, seed 1 / seed 2)::

    gait  terrain  f Hz   a = -0.6      -0.4         0.0          +0.4         +0.6
    gait1 rigid    0.2    11.0/10.0    10.1/ 9.2     8.1/ 7.3     3.0/ 1.9     0.5/-0.8
    gait1 rigid    0.4    11.0/10.5    10.5/10.2     7.4/ 7.6     4.4/ 3.5     2.1/ 1.2
    gait2 rigid    0.2    13.9/13.3    10.6/10.1     1.9/ 0.2    -4.1/-4.7    -5.9/-6.5
    gait2 rigid    0.4    16.5/13.5     9.2/ 9.1     1.8/ 0.4    -3.5/-4.7    -5.9/-6.4
    gait1 sand     0.2    10.3/ 9.9     8.8/ 8.6     6.6/ 6.2     3.3/ 2.7     2.0/ 1.5
    gait1 sand     0.4    11.9/11.4    10.1/ 9.7     7.0/ 6.4     2.7/ 2.2     1.5/ 1.2
    gait2 sand     0.2    14.0/13.5    11.3/10.4     6.6/ 5.4     2.1/ 1.1     0.5/-0.1
    gait2 sand     0.4    12.6/11.8     9.8/ 9.3     4.9/ 4.0     0.1/-0.7    -0.9/-1.3

The stand-in turns by itself (column a = 0): its per-joint play, stiffness and friction
spread make one end of the body sidewind more than the other (0.2-8 deg per cycle on this
robot; on other robot seeds at 0.4 Hz on rigid ground gait1 turns 4-9 and gait2 -2-+4, the
nominal robot +1.4 and -6.6). The asymmetry adds to that: |a| in [0.4, 0.6] (the tail end
gripping 2.2-3.3 times the head end, or the other way round) changes the turn by 2-14 deg
per cycle (gait1 2-8, gait2 4-14), so trials drawn with ``--friction-asymmetry 0.4 0.6``
turn 9-16.5 deg per cycle with one sign and -6.5-+4.4 with the other: the random sign
makes half the trials turn against the robot's own turn, some of them to nearly straight.
A servo-horn zero offset on the yaw joints (the other hidden asymmetry tried) bends the
body but hardly steers a sidewinder: 3-15 deg of offset (either sign) changed the turn by at
most 7 deg per cycle, not monotonically in the offset, and with opposite signs for gait1 and
gait2, so it was not kept.
"""

from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from cobra_twin.datasets.groundtruth import groundtruth_of
from cobra_twin.datasets.hardware import HardwareConfig, HardwareStandIn, ServoLog, make_hardware
from cobra_twin.datasets.recording import (
    JointCommandStream,
    StereoFrame,
    StereoSequence,
    TrialRecording,
)
from cobra_twin.datasets.render import CameraRig, SceneConfig, d435i_rig, stereo_frames
from cobra_twin.datasets.sensors import (
    BatteryConfig,
    ImuConfig,
    JointSensorConfig,
    MocapConfig,
    TruthTrajectory,
    mean_pack_current_a,
    pack_voltage_v,
    present_current_a,
    sample_times,
    simulate_battery,
    simulate_imu,
    simulate_joint_states,
    simulate_mocap,
    to_ns,
)
from cobra_twin.errors import ConfigError, CobraTwinError, DatasetError
from cobra_twin.model.kinematics import pose_matrix
from cobra_twin.model.spec import COBRA
from cobra_twin.sim.gaits import DEFAULT_RAMP_S, GAITS, Gait, make_gait
from cobra_twin.sim.recording import SimRun
from cobra_twin.sim.terrain import Terrain, make_terrain
from cobra_twin.sim.twin import SimConfig, Twin

#: 2026-01-01T00:00:00Z: trial clocks start on an epoch stamp, as a real log's do.
DEFAULT_START_NS = 1_767_225_600_000_000_000
# appended streams keep the earlier ones' seeds (SeedSequence children are positional)
_SEED_STREAMS = ("start", "ground", "imu", "joints", "battery", "mocap", "image", "scene", "asymmetry")
#: Largest |friction_asymmetry| a trial may have (e^3 = 20x friction from one end to the other).
MAX_FRICTION_ASYMMETRY = 1.5


@dataclass(frozen=True)
class TrialConfig:
    """Everything that defines one synthetic trial.

    Attributes
    ----------
    gait : gait registry name (``gait1``, ``gait2``, ...); ``freq_hz`` its frequency.
    terrain : ``rigid`` or ``sand`` (any registry terrain; rocks are drawn on all).
    duration_s : trial length, s.
    seed : trial seed (sensor noise, start heading, per-trial friction, scene).
    hardware : the robot's perturbations (its own seed).
    images : render the stereo pair; False yields black frames at the same stamps without
        rendering (fast, for tests and runs that need only the other streams).
    resolution : ``424x240`` or ``848x480``; ``camera_hz`` the frame rate (15).
    mocap : None = as the paper (rigid trials yes, sand trials no); True / False forces it.
    start_ns : trial clock origin, ns since the Unix epoch.
    trial_id : name; derived from gait, terrain, frequency and seed when empty.
    ground_mu_trial_spread : relative std of the per-trial ground friction (moisture, wear).
    friction_asymmetry : signed left/right ground-friction asymmetry of this trial, a: link
        i's ground friction is scaled by ``exp(a * s_i)``, s_i running linearly from -1 (head)
        to +1 (tail), so the tail end grips ``exp(2 a)`` times the head end (a > 0). A
        sidewinder lies across its track, so its two ends run on the two sides of the lane
        (one damper, dustier or more worn than the other): the grippier end lags and the
        body turns, with nothing of it in ``/joint_commands``. 0 (default) for none; the
        measured turn per cycle is in this module's documentation.
    still_s : still start, s: the robot lies straight with zero goals this long before the
        gait's ramp begins (the gait's phase counts from its end).
    ramp_s : length of the gait's start-up ramp, s (the gait library's 2 s by default).
    terrain_params : (name, value) pairs passed to the terrain's constructor (friction,
        contact stiffness and damping, sand ``zeta``, a heightfield's ``heights_m``); empty
        for the registry's defaults.
    """

    gait: str = "gait1"
    terrain: str = "rigid"
    freq_hz: float = 0.3
    duration_s: float = 20.0
    seed: int = 0
    hardware: HardwareConfig = field(default_factory=HardwareConfig)
    images: bool = True
    resolution: str = "424x240"
    camera_hz: float = 15.0
    mocap: bool | None = None
    start_ns: int = DEFAULT_START_NS
    trial_id: str = ""
    notes: str = ""
    ground_mu_trial_spread: float = 0.05
    imu: ImuConfig = field(default_factory=ImuConfig)
    joints: JointSensorConfig = field(default_factory=JointSensorConfig)
    battery: BatteryConfig = field(default_factory=BatteryConfig)
    mocap_config: MocapConfig = field(default_factory=MocapConfig)
    dt_s: float = 1.0e-3
    friction_asymmetry: float = 0.0
    still_s: float = 0.0
    ramp_s: float = DEFAULT_RAMP_S
    terrain_params: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        if not self.duration_s >= 1.0:
            raise ConfigError(f"trial duration {self.duration_s} s is too short; give at least 1 s")
        if not 0.0 < self.freq_hz <= 2.0:
            raise ConfigError(f"gait frequency {self.freq_hz} Hz outside (0, 2] Hz")
        if not 1.0 <= self.camera_hz <= 90.0:
            raise ConfigError(f"camera rate {self.camera_hz} Hz outside 1..90 Hz")
        if self.gait not in GAITS:
            raise ConfigError(f"unknown gait {self.gait!r}; choose one of {sorted(GAITS)}")
        self.make_terrain()  # raises ConfigError naming the known terrains
        if not abs(self.friction_asymmetry) <= MAX_FRICTION_ASYMMETRY:
            raise ConfigError(f"friction asymmetry {self.friction_asymmetry} outside +-{MAX_FRICTION_ASYMMETRY:g}")
        if not (math.isfinite(self.still_s) and math.isfinite(self.ramp_s) and self.still_s >= 0 and self.ramp_s >= 0):
            raise ConfigError(f"still {self.still_s} s and ramp {self.ramp_s} s must both be finite and >= 0")
        if self.still_s >= self.duration_s:
            raise ConfigError(f"a still start of {self.still_s} s leaves nothing of the {self.duration_s} s "
                              "trial; shorten it or lengthen --duration")
        self.make_gait()  # the gait checks its own parameters (hex_ring has no still start)

    def make_gait(self) -> Gait:
        """The trial's gait with its frequency, ramp and still start."""
        params: dict[str, float] = {"freq_hz": self.freq_hz, "ramp_s": self.ramp_s}
        if self.still_s > 0:
            params["still_s"] = self.still_s
        return make_gait(self.gait, **params)

    def make_terrain(self) -> Terrain:
        """The trial's ground: the registry's ``terrain`` built with ``terrain_params``."""
        return make_terrain(self.terrain, **dict(self.terrain_params))

    def friction_tilt(self, n_links: int = COBRA.n_modules) -> NDArray[np.float64]:
        """(L,) per-link ground-friction factors of ``friction_asymmetry``, head to tail."""
        factors: NDArray[np.float64] = np.exp(self.friction_asymmetry * np.linspace(-1.0, 1.0, n_links))
        return factors

    @property
    def name(self) -> str:
        """``trial_id`` or ``<gait>_<terrain>_<freq*100>_s<seed>``."""
        return self.trial_id or f"{self.gait}_{self.terrain}_f{round(self.freq_hz * 100):03d}_s{self.seed}"

    @property
    def with_mocap(self) -> bool:
        return self.terrain == "rigid" if self.mocap is None else bool(self.mocap)

    def seeds(self) -> dict[str, int]:
        """Independent child seeds per random stream, from ``seed``."""
        return self.seeds_of(self.seed)

    @staticmethod
    def seeds_of(seed: int) -> dict[str, int]:
        """Independent child seeds per random stream of trial seed ``seed``."""
        children = np.random.SeedSequence(seed).spawn(len(_SEED_STREAMS))
        return {k: int(c.generate_state(1)[0]) for k, c in zip(_SEED_STREAMS, children)}


def draw_friction_asymmetry(trial_seed: int, low: float, high: float) -> float:
    """A trial's signed friction asymmetry: magnitude U(low, high), random sign, from the trial seed.

    Drawn on the trial seed's own ``asymmetry`` stream, so every other stream (noise, start
    heading, per-link friction) is the same as without it.

    Raises
    ------
    ConfigError
        Unless ``0 <= low <= high <= MAX_FRICTION_ASYMMETRY``.
    """
    if not 0.0 <= low <= high <= MAX_FRICTION_ASYMMETRY:
        raise ConfigError(f"friction asymmetry range [{low}, {high}] must satisfy 0 <= MIN <= MAX <= "
                          f"{MAX_FRICTION_ASYMMETRY:g}")
    rng = np.random.default_rng(TrialConfig.seeds_of(trial_seed)["asymmetry"])
    magnitude = float(rng.uniform(low, high))
    return magnitude if rng.random() < 0.5 else -magnitude


class RenderPlan(NamedTuple):
    """What the renderer replays: frame stamps, head poses, link shell poses (world)."""

    t_ns: NDArray[np.int64]
    T_world_head: NDArray[np.float64]  # (F, 4, 4)
    link_pos_m: NDArray[np.float64]  # (F, L-1, 3) shell centres of links 1..L-1
    link_quat_xyzw: NDArray[np.float64]  # (F, L-1, 4)


class TrialResult(NamedTuple):
    """A generated trial: the recording, and the run and robot behind it (for tests/manifests)."""

    recording: TrialRecording
    config: TrialConfig
    run: SimRun
    hardware: HardwareStandIn
    servo_log: ServoLog
    plan: RenderPlan
    rig: CameraRig
    scene: SceneConfig


def run_hardware(config: TrialConfig) -> tuple[SimRun, HardwareStandIn, ServoLog]:
    """Run the trial's gait through the hardware stand-in (the perturbed twin)."""
    seeds = config.seeds()
    hw = make_hardware(config.hardware, COBRA)
    rng_start = np.random.default_rng(seeds["start"])
    rng_mu = np.random.default_rng(seeds["ground"])
    mu = np.asarray(hw.link_mu_scale) * np.maximum(
        1.0 + config.ground_mu_trial_spread * rng_mu.standard_normal(len(hw.link_mu_scale)), 0.2)
    mu = mu * config.friction_tilt(len(hw.link_mu_scale))
    sim = SimConfig(dt_s=config.dt_s, record_hz=1.0 / config.dt_s, seed=config.seed,
                    link_mu_scale=tuple(float(x) for x in mu),
                    latch_offset_xyz_m=hw.latch_offset_xyz_m, latch_offset_rpy_rad=hw.latch_offset_rpy_rad,
                    start_heading_rad=float(rng_start.uniform(-math.pi, math.pi)))
    try:
        gait = config.make_gait()
        twin = Twin(hw.spec, config.make_terrain(), sim, servo=hw.servo, servo_model=hw.servo_model)
        run = twin.run(gait, config.duration_s)
    except CobraTwinError:
        raise
    except Exception as err:  # noqa: BLE001 - PyBullet and numpy failures become one error
        raise DatasetError(f"trial {config.name}: the hardware run failed: {err}") from err
    return run, hw, hw.servo.log()


def truth_of(run: SimRun) -> TruthTrajectory:
    """Head truth arrays from a run's ``head`` table."""
    h = run.head
    return TruthTrajectory(
        t_s=h["t_s"].to_numpy(np.float64),
        position_m=h[["x_m", "y_m", "z_m"]].to_numpy(np.float64),
        quat_xyzw=h[["qx", "qy", "qz", "qw"]].to_numpy(np.float64),
        velocity_mps=h[["vx_mps", "vy_mps", "vz_mps"]].to_numpy(np.float64),
        omega_radps=h[["wx_radps", "wy_radps", "wz_radps"]].to_numpy(np.float64),
    )


def render_plan(run: SimRun, truth: TruthTrajectory, config: TrialConfig) -> RenderPlan:
    """Frame instants at ``camera_hz`` and the poses the renderer replays at each."""
    t_f = sample_times(float(truth.t_s[-1]), config.camera_hz)
    T = pose_matrix(truth.interp(truth.position_m, t_f), truth.rotation(t_f).as_quat())
    idx = np.clip(np.rint(np.interp(t_f, truth.t_s, np.arange(truth.t_s.size))).astype(int), 0, truth.t_s.size - 1)
    names = [n.split("_")[1] for n in run.spec.link_names][1:]
    links = run.links
    pos = np.stack([links[[f"{a}_{n}_m" for a in "xyz"]].to_numpy()[idx] for n in names], axis=1)
    quat = np.stack([links[[f"q{c}_{n}" for c in "xyzw"]].to_numpy()[idx] for n in names], axis=1)
    return RenderPlan(to_ns(config.start_ns, t_f), T, pos, quat)


def _joint_streams(run: SimRun, hw: HardwareStandIn, log: ServoLog, config: TrialConfig, seeds: dict[str, int]
                   ) -> tuple[Any, JointCommandStream, Any]:
    """Joint states (shaft encoder, current), commands, and the battery that feeds them."""
    dt_s = config.dt_s
    servo = hw.servo_model
    t_steps = np.arange(log.shaft_rad.shape[0], dtype=np.float64) * dt_s
    # electrical power per joint at every step: (R i + ke w) i, no regeneration
    i_nom = present_current_a(servo, log.motor_torque_nm, log.shaft_radps, servo.params.v_nominal_v)
    p_elec = np.maximum((servo.params.array("r_ohm") * i_nom + servo.params.array("ke_v_s_per_rad")
                         * log.shaft_radps) * i_nom, 0.0)
    ocv = pack_voltage_v(t_steps, np.zeros_like(t_steps), config.battery)
    pack_a = mean_pack_current_a(p_elec, ocv, config.battery, run.spec.n_modules)
    v_pack = pack_voltage_v(t_steps, pack_a, config.battery)
    t_j = sample_times(float(t_steps[-1]), config.joints.rate_hz)
    k = np.clip(np.rint(t_j / dt_s).astype(int), 0, t_steps.size - 1)
    current = present_current_a(servo, log.motor_torque_nm[k], log.shaft_radps[k], v_pack[k, None])
    states = simulate_joint_states(t_j, log.shaft_rad[k], log.shaft_radps[k], current, config.joints,
                                   config.start_ns, seeds["joints"], servo.params.current_lsb_a)
    qcmd = run.joints[[f"qcmd_{n.split('_')[1]}_rad" for n in run.spec.joint_names]].to_numpy()
    commands = JointCommandStream(to_ns(config.start_ns, t_j), qcmd[np.clip(k, 0, qcmd.shape[0] - 1)])
    battery = simulate_battery(t_steps, v_pack, config.battery, config.start_ns, seeds["battery"])
    return states, commands, battery


def _metadata(config: TrialConfig, run: SimRun) -> dict[str, str]:
    desc = run.gait.describe() if hasattr(run.gait, "describe") else {}
    date = dt.datetime.fromtimestamp(config.start_ns / 1e9, tz=dt.timezone.utc)
    return {
        "trial_id": config.name,
        "terrain": config.terrain,
        "gait": config.gait,
        "amp_yaw_deg": f"{float(desc.get('amp_yaw_deg', float('nan'))):g}",
        "amp_pitch_deg": f"{float(desc.get('amp_pitch_deg', float('nan'))):g}",
        "freq_hz": f"{config.freq_hz:g}",
        "date": date.date().isoformat(),
        "notes": config.notes or f"synthetic trial (cobra-twin generate), seed {config.seed}, "
                                 f"robot seed {config.hardware.seed}",
    }


def _stereo(plan: RenderPlan, rig: CameraRig, scene: SceneConfig, config: TrialConfig, seed: int) -> StereoSequence:
    radius, length = COBRA.radius_m, COBRA.module_length_m
    h, w = rig.calibration.height, rig.calibration.width

    def frames() -> Any:
        if not config.images:
            black = np.zeros((h, w), np.uint8)
            return (StereoFrame(int(t), black, black) for t in plan.t_ns)
        return stereo_frames(rig, scene, plan.t_ns, plan.T_world_head, plan.link_pos_m, plan.link_quat_xyzw,
                             radius, length, seed=seed)

    return StereoSequence(plan.t_ns, frames)


def generate_trial(config: TrialConfig) -> TrialResult:
    """Run the perturbed twin and build the trial's recording (images lazily).

    Raises
    ------
    ConfigError for bad parameters; DatasetError if the run or a stream cannot be made.
    """
    seeds = config.seeds()
    run, hw, log = run_hardware(config)
    truth = truth_of(run)
    rig = d435i_rig(config.resolution)
    scene = SceneConfig.for_terrain(config.terrain, seeds["scene"] % (2**31))
    plan = render_plan(run, truth, config)
    states, commands, battery = _joint_streams(run, hw, log, config, seeds)
    imu = simulate_imu(truth, rig.T_head_imu, config.imu, config.start_ns, seeds["imu"])
    mocap = simulate_mocap(truth, config.mocap_config, config.start_ns, seeds["mocap"]) if config.with_mocap else None
    extra = {"generator": "cobra_twin.datasets.trial", "seed": str(config.seed),
             "robot_seed": str(config.hardware.seed), "imu_time_offset_s": f"{config.imu.time_offset_s:g}",
             "start_heading_rad": f"{run.config.start_heading_rad:.6f}",
             "still_s": f"{config.still_s:g}", "ramp_s": f"{config.ramp_s:g}",
             "friction_asymmetry": f"{config.friction_asymmetry:g}"}
    recording = TrialRecording(
        metadata=_metadata(config, run), imu=imu, joint_states=states, joint_commands=commands, battery=battery,
        camera=rig.calibration, tf_static=rig.tf_static(), stereo=_stereo(plan, rig, scene, config, seeds["image"]),
        groundtruth=groundtruth_of(run, log, config.start_ns, config.dt_s), mocap=mocap, extra=extra)
    return TrialResult(recording, config, run, hw, log, plan, rig, scene)
