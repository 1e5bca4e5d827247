"""A twin run (:class:`~cobra_twin.sim.recording.SimRun`) as the shared run model.

The twin knows its whole-body centre of mass exactly (the link centres PyBullet reports,
weighted by the spec's module masses), applies its torques itself, and its servo model
gives the current each torque needs; so the twin's figures come out of the same
``cobra_twin.locomotion`` code as a field log's.

Two ways to the same view: :func:`run_of` takes it from a run's tables; :func:`record_view`
records it while the twin runs (:class:`ViewRecorder`: only the view's samples and columns,
no table at the record rate), for a caller that needs the view and not the tables (replay).
Both give the same arrays, bit for bit (tests/sim/test_run_view.py).
"""

from __future__ import annotations

from itertools import chain
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import pandas as pd
import pybullet as p
from numpy.typing import NDArray

from cobra_twin.contract import NOMINAL_PACK_VOLTAGE_V
from cobra_twin.locomotion.run import Run
from cobra_twin.model.servo import ServoModel
from cobra_twin.model.spec import CobraSpec
from cobra_twin.sim import recording
from cobra_twin.sim.recording import CONTACT_FORCE_THRESHOLD_N, BlockRecorder, SimRun, read_contact_forces
from cobra_twin.spool import RowSpool

if TYPE_CHECKING:  # the twin imports the recorders; the view only needs it to run one
    from cobra_twin.sim.twin import Twin

F64 = NDArray[np.float64]

#: The twin's runs start on this stamp unless told otherwise (2026-01-01T00:00:00Z), like a log's.
DEFAULT_T0_NS = 1_767_225_600_000_000_000


def view_stride(t_s: F64, rate_hz: float | None) -> int:
    """Record samples (at times ``t_s`` (N,), s) per sample of a view at ``rate_hz`` (None: all)."""
    if rate_hz is None or t_s.size <= 1:
        return 1
    dt = float(np.median(np.diff(t_s)))
    return max(int(round(1.0 / (rate_hz * dt))), 1)


def run_of(sim: SimRun, *, rate_hz: float | None = 100.0, t0_ns: int = DEFAULT_T0_NS,
           servo: ServoModel | None = None, v_bus_v: float = NOMINAL_PACK_VOLTAGE_V,
           name: str | None = None) -> Run:
    """The twin run on the shared run model.

    Parameters
    ----------
    sim : the twin run.
    rate_hz : sample rate of the view (the logs' joint rate, 100 Hz, by default); None keeps
        every recorded sample.
    t0_ns : absolute stamp of the run's t = 0.
    servo : servo model for the current each applied torque needs (nominal XH540 when None).
    v_bus_v : the twin's bus voltage, V.
    """
    t = sim.t_s
    idx = np.arange(t.size)[::view_stride(t, rate_hz)]
    spec = sim.spec
    jn = [n.split("_")[1] for n in spec.joint_names]
    ln = [n.split("_")[1] for n in spec.link_names]
    j, h, lk = sim.joints, sim.head, sim.links

    def cols(df: pd.DataFrame, fmt: str, ids: list[str]) -> F64:
        out: F64 = df[[fmt.format(i) for i in ids]].to_numpy(np.float64)[idx]
        return out

    links = np.stack([cols(lk, f"{a}_{{}}_m", ln) for a in "xyz"], axis=-1)
    return _view(spec, t[idx], cols(j, "q_{}_rad", jn), cols(j, "dq_{}_radps", jn), cols(j, "tau_{}_nm", jn),
                 cols(j, "qcmd_{}_rad", jn), h[["x_m", "y_m", "z_m"]].to_numpy(np.float64)[idx],
                 h[["qx", "qy", "qz", "qw"]].to_numpy(np.float64)[idx], links,
                 t0_ns=t0_ns, servo=servo, v_bus_v=v_bus_v,
                 name=name or f"twin:{sim.gait_name}@{sim.terrain_name}")


def _view(spec: CobraSpec, t_s: F64, q: F64, dq: F64, tau: F64, qcmd: F64, head_p: F64, head_quat: F64,
          links: F64, *, t0_ns: int, servo: ServoModel | None, v_bus_v: float, name: str) -> Run:
    """The run view of the sampled arrays: (N,) s, (N, J) rad, rad/s, N m, rad, (N, 3) m,
    (N, 4) xyzw, (N, L, 3) m link centres; the centre of mass and the currents computed here."""
    m = np.asarray(spec.module_masses_kg, dtype=np.float64)
    com = np.einsum("nlk,l->nk", links, m / m.sum())
    sm = servo if servo is not None else ServoModel()
    v = np.full(t_s.size, v_bus_v)
    t_ns = t0_ns + np.rint(t_s * 1e9).astype(np.int64)
    i_a = np.empty_like(tau)  # elementwise: a block of samples at a time keeps its temporaries small
    block = recording.BLOCK_STEPS
    for a in range(0, t_s.size, block):
        b = a + block
        i_a[a:b] = sm.current_from_torque(tau[a:b], dq[a:b], v[a:b, None])
    return Run(name=name, t_ns=t_ns, t0_ns=t0_ns, q_rad=q, dq_radps=dq, qcmd_rad=qcmd, tau_nm=tau,
               i_a=i_a, v_pack_v=v, head_p_m=head_p,
               head_quat_xyzw=head_quat, com_m=com, link_p_m=links, pose_source="twin", com_source="exact",
               mass_kg=float(m.sum()), spec_source="twin spec")


class ViewArrays(NamedTuple):
    """A recorded run view's arrays, one row per view sample: ``q``, ``dq``, ``tau``, ``qcmd``
    (N, J) rad, rad/s, N m, rad; ``head_p`` (N, 3) m; ``head_quat`` (N, 4) xyzw; ``links``
    (N, L, 3) m link centres; ``in_contact`` (N, L) bool."""

    q: F64
    dq: F64
    tau: F64
    qcmd: F64
    head_p: F64
    head_quat: F64
    links: F64
    in_contact: NDArray[np.bool_]


class ViewRecorder(BlockRecorder):
    """Records a twin run's view directly: every ``every`` steps the joint state, torque and
    goal, the head pose, the link centres and the contact states (``in_contact`` (N, L): normal
    force above the tables' threshold).

    The view's rows of the block being simulated are held in memory; at each block's end they
    go to a :class:`~cobra_twin.spool.RowSpool` on disk, read back whole by :meth:`finish` once the twin's run is
    over: the view (0.08 MB per simulated second at 100 Hz) is then never in memory beside the
    physics client's own heap (some 40 MB, freed at its disconnect), and the twin's peak does
    not grow with the run's length. The arrays are those recorded, bit for bit.

    Parameters
    ----------
    spec, n_steps, block_steps : as :class:`~cobra_twin.sim.recording.BlockRecorder`.
    every : steps between the view's samples (:func:`record_view` gives run_of's).
    dt_s : physics step, s.
    """

    def __init__(self, spec: CobraSpec, n_steps: int, every: int, dt_s: float,
                 block_steps: int | None = None) -> None:
        super().__init__(spec, n_steps, every, block_steps)
        nj, nl = spec.n_joints, spec.n_modules
        self.t_s = np.arange(0, n_steps, every).astype(np.float64) * dt_s
        f64, rows = np.dtype(np.float64), self.block // every  # a block is whole sample intervals
        shapes: dict[str, tuple[tuple[int, ...], np.dtype[Any]]] = {
            "q": ((nj,), f64), "dq": ((nj,), f64), "tau": ((nj,), f64), "qcmd": ((nj,), f64),
            "head_p": ((3,), f64), "head_quat": ((4,), f64), "links": ((nl, 3), f64),
            "in_contact": ((nl,), np.dtype(bool))}
        self._block = {name: np.zeros((rows, *shape), dtype) for name, (shape, dtype) in shapes.items()}
        self._spool = RowSpool(shapes, prefix="cobra-twin-view-")
        self._link_rows = self._block["links"].reshape(rows, nl * 3)  # a view: a sample writes one row
        self._fn = np.zeros(nl)  # a sample's normal forces, N

    def sample(self, i: int, cid: int, robot: int, ground: int, links: list[int]) -> None:
        k = i // self.every - self._k0  # the sample's row in the block
        b = self._block
        pos, orn = p.getBasePositionAndOrientation(robot, physicsClientId=cid)
        b["head_p"][k] = pos
        b["head_quat"][k] = orn
        ls = p.getLinkStates(robot, links, physicsClientId=cid)
        self._link_rows[k] = pos + tuple(chain.from_iterable([s[0] for s in ls]))
        fn = self._fn
        fn[:] = 0.0
        read_contact_forces(cid, robot, ground, fn)
        np.greater(fn, CONTACT_FORCE_THRESHOLD_N, out=b["in_contact"][k])

    def _reduce(self, rows: slice, q: F64, dq: F64, tau: F64, qcmd: F64) -> None:
        b, n = self._block, rows.stop - rows.start
        for name, x in (("q", q), ("dq", dq), ("tau", tau), ("qcmd", qcmd)):
            b[name][:n] = x[::self.every]
        self._spool.append({name: a[:n] for name, a in b.items()})

    def finish(self) -> ViewArrays:
        """The view's arrays, whole (read back from the spool: call once, after the run)."""
        return ViewArrays(**self._spool.read())


def record_view(twin: Twin, gait: Any, duration_s: float, *, rate_hz: float | None = 100.0,
                t0_ns: int = DEFAULT_T0_NS, servo: ServoModel | None = None,
                v_bus_v: float = NOMINAL_PACK_VOLTAGE_V, name: str | None = None,
                seed: int | None = None) -> tuple[Run, NDArray[np.bool_]]:
    """``run_of(twin.run(gait, duration_s), ...)`` and the twin's (N, L) contact states on its
    samples, recorded as the twin runs: the same values, without the run's tables.

    Parameters as :func:`run_of` (the view's samples are the record samples ``run_of`` would keep).
    """
    cfg, spec = twin.config, twin.spec

    def make(n_steps: int) -> ViewRecorder:
        t_rec = np.arange(0, n_steps, cfg.record_every).astype(np.float64) * cfg.dt_s
        return ViewRecorder(spec, n_steps, cfg.record_every * view_stride(t_rec, rate_hz), cfg.dt_s)

    rec, _ = twin.record(gait, duration_s, make, seed=seed)  # the physics client is gone here
    v = rec.finish()
    terrain = str(twin.terrain.info().get("terrain", ""))
    run = _view(spec, rec.t_s, v.q, v.dq, v.tau, v.qcmd, v.head_p, v.head_quat, v.links,
                t0_ns=t0_ns, servo=servo, v_bus_v=v_bus_v,
                name=name or f"twin:{getattr(gait, 'name', type(gait).__name__)}@{terrain}")
    return run, v.in_contact
