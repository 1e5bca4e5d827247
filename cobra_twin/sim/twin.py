"""The PyBullet twin of COBRA: a gait and a terrain in, the tables a log would give out.

One ``Twin.run`` = one fresh PyBullet DIRECT client (its own id, passed on every call, so
several twins coexist in a process), 1 kHz steps, the 11 joints torque-controlled (the
default velocity motors disabled) by a ``ServoEmulator`` (the paper's PID by default),
the head-tail latch as a fixed constraint when the gait is latched, terrain forces each
step where the terrain has them (sand). Same spec, terrain, gait, config and seed give
the same run, bit for bit.

Records (``SimRun``) are sampled every ``1 / record_hz`` s (default 200 Hz; 1 kHz = every step):
the state at the start of a step (before its torques), the torque applied during it, and
contact truth from the solver's last step. ``power.p_mech_w`` is the mean over the record
interval of sum_j tau_j dq_j (signed), so that it integrates to the work done.

Choices worth knowing (each documented where it is made):
- the PID's derivative is applied implicitly (``servo_emulation``): explicit, Kd = 30 at
  1 kHz chatters on a 0.6 kg module;
- a latched gait starts in its formed ring (its targets from ``gait.ramp_s`` on), standing
  on a side, tipped 5 deg past its downhill corner (``placement``): the paper sets the ring
  going by a centre-of-mass shift, and a regular hexagon does not tip on 10 deg from rest;
- contact values: rigid ground per contact point, sand per link (``terrain``, ``sand``);
- speed (``benchmarks/twin_speed.py``, Gait 1 on rigid ground): per 1 ms step some 48 us
  PyBullet (some 5 us per contact point on top of some 10 us for the bare 12-link body: 5-8
  points during a gait) and some 35 us Python, measured in thread CPU time per step: joint
  read 7, PID 8, torque write 3, tables 6 and plant refresh 5 (both amortised), the rest the
  loop; nearly all of it numpy and PyBullet call overhead on 11-element arrays, at the same
  bits as the arithmetic needs. The default runs at about 12-13x real time on one core. The
  collision set-ups tried cut the PyBullet half by a fifth at most (crowned hull: 5.4 instead
  of 6.6 points; 20 solver iterations or a 1e-4 solver residual: the solver converges first;
  no rows for separated points: there are almost none), so 20x takes the ``fast`` profile of
  ``SPEED_PROFILES`` (a 2 ms step), at the cost in the paper table given there. On sand the
  RFT drag (numpy, every ``drag_every`` steps: some 160 us an update, a third of it the RFT
  forces) about triples the Python part.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from itertools import chain
from pathlib import Path
from typing import Any, TypeVar, cast

import numpy as np
import pybullet as p
from numpy.typing import ArrayLike, NDArray

from cobra_twin.contract import GRAVITY_MPS2, NOMINAL_PACK_VOLTAGE_V
from cobra_twin.errors import ConfigError, SimulationError
from cobra_twin.model.kinematics import face_points, link_poses, quat_xyzw_from_matrix
from cobra_twin.model.servo import ServoModel
from cobra_twin.model.spec import COBRA, CobraSpec
from cobra_twin.model.urdf import shell_profile_yz, write_urdf
from cobra_twin.sim.placement import ring_start, snake_start
from cobra_twin.sim.recording import BlockRecorder, Recorder, SimRun
from cobra_twin.sim.sand import HeldForces, apply_held_forces, hold_link_forces
from cobra_twin.sim.servo_emulation import PidServo, ServoEmulator
from cobra_twin.sim.terrain import RigidTerrain, ShellGeometry, Terrain

COLLISION_POINTS = {"shell": 4, "crowned": 1}  # contact points of a resting link

#: Named set-ups for ``SimConfig.profile``. ``paper``: the defaults (the paper's 1 ms step).
#: ``fast``: a 2 ms physics and servo step, tables at 100 Hz: about 1.8x the default's speed
#: (benchmarks/twin_speed.py, >= 20x real time on an idle core); in the paper table
#: (benchmarks/paper_table.py --dt 0.002 --record-hz 100 --before) every target keeps its
#: verdict (11 of 13 pass, as at 1 ms); speeds and mean powers move by at most 5 % (sidewinding
#: 0.246 -> 0.234 m/s, 18.2 -> 19.0 W), the costs of transport by +6 % (electrical) and +10 %
#: (mechanical), lateral rolling's peak torque by -14 %, the hex-ring's advance per roll by
#: 0.1 %; the peak normal forces, impulses sampled at the table rate, by -4 to -33 %.
#: Use it where speed matters more than those few per cent (studies, calibration sweeps), and
#: replay a trial at the step it was generated with.
SPEED_PROFILES: dict[str, dict[str, Any]] = {
    "paper": {},
    "fast": {"dt_s": 2.0e-3, "record_hz": 100.0},
}
PLANT_EVERY = 20  # steps between refreshes of the servo emulator's plant inertia (20 ms)
_F64 = NDArray[np.float64]  # for cast() in the loop: subscripting NDArray there costs ~3.4 us a call
Block = tuple[int, NDArray[np.float64], NDArray[np.float64]]  # first step, qcmd and dqcmd (m, n_joints)
R = TypeVar("R", bound=BlockRecorder)


@dataclass(frozen=True)
class SimConfig:
    """How a run is simulated and recorded.

    Attributes
    ----------
    dt_s : physics step, s (the paper: 1 ms).
    record_hz : table rate, Hz; a divisor of 1 / dt_s. Default 200 Hz: contact truth and
        poses every 5 ms (impacts last ~100 ms in the paper), joint power averaged exactly
        over each interval; 1000 gives every step at about 15 % more cost.
    seed : seed of every random draw (friction spread).
    v_bus_v : pack voltage for the servo model's electrical power, V.
    solver_iterations : PyBullet constraint-solver iterations per step.
    friction_spread : relative standard deviation of the per-link friction (hardware
        stand-in: shells wear differently); factor 1 + spread * N(0, 1), clipped at 0.2.
    link_mu_scale : explicit per-link friction factors (n_modules,), instead of the spread.
    command_offset_rad : added to every goal position, scalar or (n_joints,) (the paper's
        fix for latch misalignment was a 3-5 deg offset on the final joint commands).
    latch_offset_xyz_m, latch_offset_rpy_rad : pose error of the latch (tail face in the
        head face's frame) for a hardware stand-in; zero closes it face to face.
    hex_release : ``tip`` or ``rest`` (see ``placement``); hex_tip_margin_deg how far past
        its downhill corner the ring's centre of mass starts (5 deg, about 2.5 cm: the ring,
        held only by the PID, sags some 6 mm under its own weight at release and its centre
        of mass moves back by about a centimetre; 2 deg let it fall back on level ground).
    start_xy_m, start_heading_rad : where the head starts and where it points.
    clearance_m : gap under the lowest shell point at the start.
    collision : ``shell`` (default: the flat-bottomed shell itself, up to four contact
        points per link) or ``crowned`` (the shell made strictly convex by 1.5 mm, one
        point per resting link, ``model.urdf.crowned_vertices``). The crowned hull is about
        4x cheaper for a robot lying still, but during gaits (5-8 points in all) it saves
        little, and its single point takes a link's whole contact stiffness, so impact
        peaks are about twice the shell's: keep the shell unless a run is mostly at rest.
    contact_breaking_threshold_m : PyBullet's contactBreakingThreshold (its default 2 cm;
        here 1 mm): speculative contact points closer than this are kept and cost solver rows.
    drag_every : terrain drag (sand) is recomputed every this many steps and the same
        forces re-applied in between (2: every 2 ms; 1: every step).
    initial_q_rad : joint angles (n_joints,) the robot starts in, rad (a replay starts from
        the trial's first encoder reading); None starts in the first goal position.
    """

    dt_s: float = 1.0e-3
    record_hz: float = 200.0
    seed: int = 0
    v_bus_v: float = NOMINAL_PACK_VOLTAGE_V
    solver_iterations: int = 50
    friction_spread: float = 0.0
    link_mu_scale: tuple[float, ...] | None = None
    command_offset_rad: float | tuple[float, ...] = 0.0
    latch_offset_xyz_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    latch_offset_rpy_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    hex_release: str = "tip"
    hex_tip_margin_deg: float = 5.0
    start_xy_m: tuple[float, float] = (0.0, 0.0)
    start_heading_rad: float = 0.0
    clearance_m: float = 1.0e-3
    collision: str = "shell"
    contact_breaking_threshold_m: float = 1.0e-3
    drag_every: int = 2
    initial_q_rad: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if not 1e-4 <= self.dt_s <= 1e-2:
            raise ConfigError(f"dt_s is {self.dt_s}; use 1e-4 .. 1e-2 s (the paper: 1e-3)")
        ratio = 1.0 / (self.dt_s * self.record_hz)
        if self.record_hz <= 0 or abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ConfigError(
                f"record_hz {self.record_hz} must divide the sim rate {1 / self.dt_s:g} Hz"
            )
        if self.friction_spread < 0:
            raise ConfigError(f"friction_spread must be >= 0, got {self.friction_spread}")
        if self.collision not in COLLISION_POINTS:
            raise ConfigError(f"collision is {self.collision!r}; use one of {sorted(COLLISION_POINTS)}")
        if not (isinstance(self.drag_every, int) and 1 <= self.drag_every <= 20):
            raise ConfigError(f"drag_every is {self.drag_every}; use an integer in 1..20")
        if not self.contact_breaking_threshold_m > 0:
            raise ConfigError("contact_breaking_threshold_m must be > 0")
        if self.hex_release not in ("tip", "rest"):
            raise ConfigError(f"hex_release is {self.hex_release!r}; use 'tip' or 'rest'")

    @classmethod
    def profile(cls, name: str, **overrides: Any) -> SimConfig:
        """The named set-up of ``SPEED_PROFILES`` with ``overrides`` on top.

        Raises
        ------
        ConfigError for an unknown name.
        """
        if name not in SPEED_PROFILES:
            raise ConfigError(f"unknown speed profile {name!r}; use one of {sorted(SPEED_PROFILES)}")
        return cls(**{**SPEED_PROFILES[name], **overrides})

    @property
    def record_every(self) -> int:
        return int(round(1.0 / (self.dt_s * self.record_hz)))


def _euler_quat(rpy: tuple[float, float, float]) -> list[float]:
    r, pch, y = rpy
    cr, sr = math.cos(r / 2), math.sin(r / 2)
    cp, sp = math.cos(pch / 2), math.sin(pch / 2)
    cy, sy = math.cos(y / 2), math.sin(y / 2)
    return [sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy]


class Twin:
    """The simulation twin (see module doc).

    Parameters
    ----------
    spec : the robot (``spec.with_masses`` for per-module masses).
    terrain : a ``Terrain`` (``make_terrain``); rigid ground by default.
    config : ``SimConfig``.
    servo : a ``ServoEmulator``; a fresh ``PidServo`` with the spec's gains and peak torque
        per run when None. A given emulator is ``reset`` at the start of every run.
    servo_model : ``ServoModel`` for the electrical power column; nominal XH540 when None.
    """

    def __init__(self, spec: CobraSpec = COBRA, terrain: Terrain | None = None,
                 config: SimConfig | None = None, servo: ServoEmulator | None = None,
                 servo_model: ServoModel | None = None) -> None:
        self.spec = spec
        self.terrain: Terrain = terrain if terrain is not None else RigidTerrain()
        self.config = config if config is not None else SimConfig()
        self.servo = servo
        self.servo_model = servo_model if servo_model is not None else ServoModel()
        self.shell = ShellGeometry(spec.module_length_m, spec.radius_m, spec.flat_bottom_cut_m,
                                   shell_profile_yz(spec))

    # ------------------------------------------------------------------ commands
    def commands(self, gait: Any, duration_s: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(qcmd, dqcmd), each (N, n_joints): goal positions (rad) at every step and their rates.

        A latched gait's commands start from its formed posture: the ring is folded and
        latched before release, so the gait is sampled from ``gait.ramp_s`` on. The run
        itself takes them a block at a time (:meth:`command_block`): the same values.
        """
        n = self._n_steps(duration_s)
        return self.command_block(gait, n, 0, n)

    def _n_steps(self, duration_s: float) -> int:
        n = int(round(duration_s / self.config.dt_s))
        if n < 2:
            raise ConfigError(f"duration_s {duration_s} is shorter than two steps of {self.config.dt_s} s")
        return n

    def command_block(self, gait: Any, n: int, a: int, b: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(qcmd, dqcmd), each (b - a, n_joints): the goals (rad) and their rates (rad/s) on steps
        [a, b) of an ``n``-step run, the same values as the whole run's (:meth:`commands`).

        The rates are the whole run's ``np.gradient`` (central differences inside, one-sided at
        the run's ends): the goals are sampled one step beyond the block on each side the run has.

        Raises
        ------
        ConfigError if the gait's targets are not finite or not (steps, n_joints).
        """
        cfg, spec = self.config, self.spec
        lo, hi = max(a - 1, 0), min(b + 1, n)
        t = np.arange(lo, hi) * cfg.dt_s
        t0 = float(getattr(gait, "ramp_s", 0.0)) if getattr(gait, "latched", False) else 0.0
        q = np.asarray(gait.targets(t + t0), dtype=np.float64)
        if q.shape != (hi - lo, spec.n_joints) or not np.all(np.isfinite(q)):
            raise ConfigError(
                f"gait {getattr(gait, 'name', gait)!r} returned targets of shape {q.shape} for steps {lo}..{hi - 1} "
                f"(finite: {bool(np.all(np.isfinite(q)))}); expected ({hi - lo}, {spec.n_joints}) finite"
            )
        off = np.broadcast_to(np.asarray(cfg.command_offset_rad, dtype=np.float64), (spec.n_joints,))
        lim = spec.joint_limit_rad
        q = np.clip(q + off, -lim, lim)
        dq = np.gradient(q, cfg.dt_s, axis=0)
        return q[a - lo:b - lo], dq[a - lo:b - lo]

    def _command_blocks(self, gait: Any, n: int, block: int,
                        first: tuple[NDArray[np.float64], NDArray[np.float64]]) -> Iterator[Block]:
        """The run's commands block by block: (first step, qcmd, dqcmd); ``first`` is block 0's."""
        yield 0, first[0], first[1]
        for a in range(block, n, block):
            yield (a, *self.command_block(gait, n, a, min(a + block, n)))

    # ------------------------------------------------------------------ set-up
    def _link_mu(self, rng: np.random.Generator) -> NDArray[np.float64]:
        cfg, n = self.config, self.spec.n_modules
        if cfg.link_mu_scale is not None:
            scale = np.asarray(cfg.link_mu_scale, dtype=np.float64)
            if scale.shape != (n,) or np.any(scale <= 0):
                raise ConfigError(f"link_mu_scale needs {n} positive factors, got {cfg.link_mu_scale}")
            return scale
        draw = rng.standard_normal(n)
        return np.maximum(1.0 + cfg.friction_spread * draw, 0.2)

    def _setup(self, cid: int, urdf: Path, q0: NDArray[np.float64], latched: bool,
               rng: np.random.Generator) -> tuple[int, int, int | None, dict[str, Any]]:
        cfg, spec = self.config, self.spec
        p.setGravity(0, 0, -GRAVITY_MPS2, physicsClientId=cid)
        p.setTimeStep(cfg.dt_s, physicsClientId=cid)
        p.setPhysicsEngineParameter(numSolverIterations=cfg.solver_iterations,
                                    deterministicOverlappingPairs=1,
                                    contactBreakingThreshold=cfg.contact_breaking_threshold_m,
                                    physicsClientId=cid)
        ground = self.terrain.build(cid, COLLISION_POINTS[cfg.collision])
        robot = p.loadURDF(str(urdf), flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)
        nj = spec.n_joints
        p.setJointMotorControlArray(robot, list(range(nj)), p.VELOCITY_CONTROL,
                                    forces=[0.0] * nj, physicsClientId=cid)
        mu = self._link_mu(rng)
        for link in range(-1, nj):
            p.changeDynamics(robot, link, lateralFriction=float(mu[link + 1]), restitution=0.0,
                             linearDamping=0.0, angularDamping=0.0, jointDamping=0.0,
                             rollingFriction=0.0, spinningFriction=0.0, physicsClientId=cid)
        if latched:
            T_head = ring_start(spec, q0, self.terrain, cfg.start_xy_m, cfg.hex_release,
                                math.radians(cfg.hex_tip_margin_deg), cfg.clearance_m)
        else:
            T_head = snake_start(spec, q0, self.terrain, cfg.start_xy_m, cfg.start_heading_rad,
                                 cfg.clearance_m)
        quat = quat_xyzw_from_matrix(T_head[:3, :3][None])[0]
        p.resetBasePositionAndOrientation(robot, T_head[:3, 3].tolist(), quat.tolist(),
                                          physicsClientId=cid)
        for j in range(nj):
            p.resetJointState(robot, j, float(q0[j]), 0.0, physicsClientId=cid)
        info: dict[str, Any] = {"link_mu": (mu * self.terrain.mu).tolist()}
        latch = None
        if latched:
            head_face, tail_face = face_points(spec, link_poses(spec, q0, T_head))
            info["latch_gap_start_m"] = float(np.linalg.norm(head_face - tail_face))
            L = spec.module_length_m
            latch = p.createConstraint(
                robot, -1, robot, nj - 1, p.JOINT_FIXED, [0, 0, 0],
                parentFramePosition=[L / 2.0, 0.0, 0.0],
                childFramePosition=(np.array([-L / 2.0, 0.0, 0.0])
                                    + np.asarray(cfg.latch_offset_xyz_m)).tolist(),
                parentFrameOrientation=[0, 0, 0, 1],
                childFrameOrientation=_euler_quat(cfg.latch_offset_rpy_rad),
                physicsClientId=cid)
            p.changeConstraint(latch, maxForce=1.0e4, physicsClientId=cid)
        return robot, ground, latch, info

    # ------------------------------------------------------------------ run
    def run(self, gait: Any, duration_s: float, *, seed: int | None = None) -> SimRun:
        """Simulate ``gait`` for ``duration_s`` seconds; ``seed`` overrides ``config.seed``.

        Raises
        ------
        ConfigError for bad commands or durations; SimulationError if PyBullet fails or
        the state diverges (non-finite).
        """
        cfg, spec = self.config, self.spec
        rec, info = self.record(gait, duration_s, lambda n: Recorder(spec, n, cfg.record_every, cfg.dt_s,
                                                                     self.servo_model, cfg.v_bus_v), seed=seed)
        return rec.finish(gait=gait, terrain=self.terrain, config=cfg, spec=spec, info=info)

    def record(self, gait: Any, duration_s: float, make_recorder: Callable[[int], R], *,
               seed: int | None = None) -> tuple[R, dict[str, Any]]:
        """Simulate ``gait`` for ``duration_s`` s into the recorder ``make_recorder(n_steps)``
        gives (:meth:`run` with the tables' :class:`~cobra_twin.sim.recording.Recorder`);
        returns it filled, and the run's ``info`` (friction draw, seed, latch).

        Raises
        ------
        ConfigError, SimulationError as :meth:`run`.
        """
        cfg, spec = self.config, self.spec
        seed = cfg.seed if seed is None else int(seed)
        rng = np.random.default_rng(seed)
        n = self._n_steps(duration_s)
        rec = make_recorder(n)
        first = self.command_block(gait, n, 0, min(rec.block, n))
        latched = bool(getattr(gait, "latched", False))
        servo = self.servo if self.servo is not None else PidServo(spec.pid, spec.tau_peak_nm)
        servo.reset(spec.n_joints, cfg.dt_s, rng)
        cid = p.connect(p.DIRECT)
        if cid < 0:
            raise SimulationError("PyBullet could not open a DIRECT client")
        try:
            with tempfile.TemporaryDirectory(prefix="cobra_twin_") as tmp:
                urdf = write_urdf(spec, Path(tmp) / "cobra.urdf", collision=cfg.collision)
                q0 = first[0][0] if cfg.initial_q_rad is None else self._initial_q(cfg.initial_q_rad)
                robot, ground, latch, info = self._setup(cid, urdf, q0, latched, rng)
            self._loop(cid, robot, ground, servo, self._command_blocks(gait, n, rec.block, first), rec)
        except p.error as err:
            raise SimulationError(f"PyBullet failed during the run: {err}") from err
        finally:
            p.disconnect(physicsClientId=cid)
        info.update({"seed": seed, "latched": latched, "latch": latch is not None})
        return rec, info

    def _initial_q(self, q0: tuple[float, ...]) -> NDArray[np.float64]:
        q = np.asarray(q0, dtype=np.float64)
        if q.shape != (self.spec.n_joints,) or not np.all(np.isfinite(q)):
            raise ConfigError(f"initial_q_rad needs {self.spec.n_joints} finite angles, got shape {q.shape}")
        return np.clip(q, -self.spec.joint_limit_rad, self.spec.joint_limit_rad)

    def _loop(self, cid: int, robot: int, ground: int, servo: ServoEmulator, blocks: Iterator[Block],
              rec: BlockRecorder) -> None:
        # The hot loop: one getJointStates, one setJointMotorControlArray, one step per
        # millisecond, everything else amortised (plant every PLANT_EVERY steps, tables every
        # rec.every steps, commands and the recorder's reduction every block). Keep it lean: it
        # sets the real-time factor. The joint state goes straight from PyBullet's tuples into
        # the recorder's block rows (zip(*), no per-step array built from a list comprehension),
        # and the servo reads those rows: each is written once.
        nj = self.spec.n_joints
        joints = list(range(nj))
        drag = self.terrain.has_drag
        every = rec.every
        torque = p.TORQUE_CONTROL
        get_js, set_js, step = p.getJointStates, p.setJointMotorControlArray, p.stepSimulation
        set_plant = getattr(servo, "set_plant", None)
        servo_torque = servo.torque_nm
        drag_every = self.config.drag_every
        held = None
        q_all, dq_all, tau_all = rec.q, rec.dq, rec.tau
        for a, qcmd, dqcmd in blocks:
            for k in range(qcmd.shape[0]):
                i = a + k
                pos, vel, _, _ = zip(*get_js(robot, joints, physicsClientId=cid))
                q_all[k] = pos
                dq_all[k] = vel
                q, dq = q_all[k], dq_all[k]
                if set_plant is not None and i % PLANT_EVERY == 0:
                    set_plant(self._joint_mobility(cid, robot, pos))
                tau = servo_torque(qcmd[k], dqcmd[k], q, dq)
                set_js(robot, joints, torque, forces=tau.tolist(), physicsClientId=cid)
                tau_all[k] = tau
                if i % every == 0:
                    rec.sample(i, cid, robot, ground, joints)
                if drag:
                    if i % drag_every == 0:
                        held = self._drag(cid, robot, joints)
                    if held:
                        apply_held_forces(cid, robot, held)
                step(physicsClientId=cid)
            if not rec.end_block(a, qcmd):
                t_s = (a + qcmd.shape[0]) * self.config.dt_s
                raise SimulationError(f"the twin diverged (non-finite joint state) by t = {t_s:.3f} s; reduce dt_s")

    def _joint_mobility(self, cid: int, robot: int, q: Sequence[float]) -> NDArray[np.float64]:
        """Joint block (n_joints, n_joints) of the free robot's inverse inertia, 1/(kg m^2).

        ``q``: the joint angles (n_joints,), rad. PyBullet's (6 + n) x (6 + n) mass matrix
        comes as nested lists; ``fromiter`` over them is about twice as fast as ``asarray``.
        """
        M = p.calculateMassMatrix(robot, list(q), physicsClientId=cid)
        n = len(M)
        Minv = np.linalg.inv(np.fromiter(chain.from_iterable(M), np.float64, n * n).reshape(n, n))
        nj = self.spec.n_joints
        # float64 in, float64 out; numpy's stubs only promise floating[Any]
        return cast(_F64, Minv[-nj:, -nj:])

    def _drag(self, cid: int, robot: int, links: list[int]) -> HeldForces | None:
        base_pos, base_orn = p.getBasePositionAndOrientation(robot, physicsClientId=cid)
        base_v, base_w = p.getBaseVelocity(robot, physicsClientId=cid)
        ls = p.getLinkStates(robot, links, computeLinkVelocity=1, physicsClientId=cid)
        # one (n, 13) conversion: position, xyzw quaternion, linear and angular velocity
        state = np.array([base_pos + base_orn + base_v + base_w] + [s[0] + s[1] + s[6] + s[7] for s in ls])
        R = _rotations(state[:, 3:7])
        forces = self.terrain.drag_forces(state[:, 0:3], R, state[:, 7:10], state[:, 10:13], self.shell)
        return None if forces is None else hold_link_forces(forces)


# _rotations: the quaternion products each matrix entry needs (x y z w = 0 1 2 3), and which
# two products each entry adds or subtracts, entries in row-major order
_PROD_A = np.array([0, 0, 0, 0, 1, 1, 1, 2, 2])  # xx xy xz xw yy yz yw zz zw
_PROD_B = np.array([0, 1, 2, 3, 1, 2, 3, 2, 3])
_XX, _XY, _XZ, _XW, _YY, _YZ, _YW, _ZZ, _ZW = range(9)
_ENTRY_U = np.array([_YY, _XY, _XZ, _XY, _XX, _YZ, _XZ, _YZ, _XX])
_ENTRY_V = np.array([_ZZ, _ZW, _YW, _ZW, _ZZ, _XW, _YW, _XW, _YY])
_ENTRY_SIGN = np.array([1.0, -1.0, 1.0, 1.0, 1.0, -1.0, -1.0, 1.0, 1.0])  # u + v or u - v (= u + (-v), exactly)
_DIAGONAL = np.array([0, 4, 8])


def _rotations(quat_xyzw: NDArray[np.float64]) -> NDArray[np.float64]:
    """(n, 3, 3) rotation matrices from unit (n, 4) xyzw quaternions (PyBullet's, already unit).

    Entry by entry the textbook formula (R00 = 1 - 2 (y y + z z), R01 = 2 (x y - z w), ...),
    with each product formed once and the nine entries in a few whole-array operations: this
    runs every drag update on sand, where per-entry numpy calls cost more than the arithmetic.
    """
    prod = quat_xyzw[:, _PROD_A] * quat_xyzw[:, _PROD_B]  # (n, 9)
    R = 2 * (prod[:, _ENTRY_U] + _ENTRY_SIGN * prod[:, _ENTRY_V])
    R[:, _DIAGONAL] = 1 - R[:, _DIAGONAL]
    return R.reshape(-1, 3, 3)


def run_twin(gait: Any, duration_s: float, terrain: Terrain | None = None,
             spec: CobraSpec = COBRA, config: SimConfig | None = None,
             servo: ServoEmulator | None = None) -> SimRun:
    """One-call convenience: ``Twin(spec, terrain, config, servo).run(gait, duration_s)``."""
    return Twin(spec, terrain, config, servo).run(gait, duration_s)


def closure_gap_m(spec: CobraSpec, q_rad: ArrayLike, T_world_head: ArrayLike | None = None) -> float:
    """Distance (m) between the head's front face and the tail's rear face for posture q."""
    head, tail = face_points(spec, link_poses(spec, q_rad, T_world_head))
    return float(np.linalg.norm(head - tail))


