"""A family of hardware stand-ins and grounds, for robustness studies of the contact stage.

Each :class:`Member` is one robot on one ground: contact stiffness and damping of rigid
ground, friction 0.4-0.9, the flat-bottomed shell (the paper's, a 6 cm flat) or the round
one the twin can make (its 24-gon shell with a 1.4 cm flat: ``ROUND_SHELL_CUT_M``), module
mass +-10 %, servo backlash 0-10 deg, sand of several stiffnesses (RFT ``zeta``), and a
rippled rigid ground (``HeightfieldTerrain``). Every member's log is a contract MCAP with a
still start (the robot straight, all links down) and its ``/robot_description``: the URDF of
the robot as designed (mass scale, shell, nominal backlash), not of the stand-in's hidden
per-module spread; the shell mesh it names is written beside the log.

Logs are cached: :func:`member_log` writes ``<folder>/<member>_<digest>.mcap`` once, the
digest covering the member, the trial length and :data:`FAMILY_VERSION`.
"""

from __future__ import annotations

import hashlib
import json
import math
import struct
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from numpy.typing import NDArray

from cobra_twin import contract
from cobra_twin.datasets.hardware import HardwareConfig
from cobra_twin.datasets.mcap_writer import write_mcap
from cobra_twin.datasets.trial import TrialConfig, generate_trial
from cobra_twin.errors import DatasetError
from cobra_twin.model.spec import COBRA, CobraSpec
from cobra_twin.model.urdf import urdf_text, write_shell_obj
from cobra_twin.model.urdf_read import ROUND_SHELL_CUT_M

FAMILY_VERSION = 1
#: the trial shape of every member: a still start, then the gait (2 s ramp)
STILL_S = 2.0
DURATION_S = 12.0


@dataclass(frozen=True)
class Member:
    """One robot on one ground.

    ``shell``: ``flat`` (the spec's flat underside) or ``round``; ``mass_scale`` scales every
    module; ``backlash_deg`` the per-joint play range (drawn per joint); ``terrain_params``
    go to the terrain's constructor.
    """

    name: str
    terrain: str = "rigid"
    terrain_params: tuple[tuple[str, Any], ...] = ()
    gait: str = "gait1"
    freq_hz: float = 0.3
    shell: str = "flat"
    mass_scale: float = 1.0
    backlash_deg: tuple[float, float] = (2.0, 10.0)
    seed: int = 1
    robot_seed: int = 0

    def __post_init__(self) -> None:
        if self.shell not in ("flat", "round"):
            raise DatasetError(f"member {self.name}: shell {self.shell!r}; use 'flat' or 'round'")

    @property
    def flat_bottom_cut_m(self) -> float:
        return COBRA.flat_bottom_cut_m if self.shell == "flat" else ROUND_SHELL_CUT_M

    @property
    def ground(self) -> str:
        """``rigid`` or ``sand``: the kind of ground the study groups members by."""
        return "sand" if self.terrain == "sand" else "rigid"

    def hardware(self) -> HardwareConfig:
        lo, hi = self.backlash_deg
        return HardwareConfig(backlash_min_deg=lo, backlash_max_deg=hi, seed=self.robot_seed,
                              mass_scale=self.mass_scale, flat_bottom_cut_m=self.flat_bottom_cut_m)

    def trial_config(self, duration_s: float = DURATION_S, still_s: float = STILL_S) -> TrialConfig:
        return TrialConfig(gait=self.gait, terrain=self.terrain, freq_hz=self.freq_hz, duration_s=duration_s,
                           seed=self.seed, hardware=self.hardware(), images=False, still_s=still_s,
                           trial_id=f"family_{self.name}", terrain_params=self.terrain_params,
                           notes=f"stand-in family member {self.name}")

    def designed_spec(self) -> CobraSpec:
        """The robot as designed: the spec's masses times ``mass_scale``, the member's shell."""
        from dataclasses import replace

        return replace(COBRA, flat_bottom_cut_m=self.flat_bottom_cut_m,
                       module_masses_kg=tuple(m * self.mass_scale for m in COBRA.module_masses_kg))

    def describe(self) -> dict[str, Any]:
        """Plain values (the heightfield grid summarised), for a benchmark's output."""
        d = asdict(self)
        d["terrain_params"] = {k: (f"grid {np.shape(v)}" if k == "heights_m" else v) for k, v in self.terrain_params}
        return d


def ripples(amplitude_m: float = 0.008, wavelength_m: float = 0.5, size_m: float = 8.0,
            cell_m: float = 0.05) -> NDArray[np.float64]:
    """Heights (n, n) of a rippled ground: crossed sines of ``amplitude_m`` / 2 each."""
    x = np.arange(-size_m / 2, size_m / 2 + 1e-9, cell_m)
    k = 2 * math.pi / wavelength_m
    h: NDArray[np.float64] = 0.5 * amplitude_m * (np.sin(k * x)[None, :] + np.sin(0.7 * k * x + 1.0)[:, None])
    return h


def _rigid(mu: float, k: float = 1.0e4, d: float = 1.0e3) -> tuple[tuple[str, Any], ...]:
    return (("mu", mu), ("stiffness_n_per_m", k), ("damping_ns_per_m", d))


def _sand(zeta: float, mu: float = 0.4) -> tuple[tuple[str, Any], ...]:
    return (("zeta", zeta), ("mu", mu))


def family() -> tuple[Member, ...]:
    """The study's members (see module doc); :data:`TRAIN` names those constants are chosen on."""
    return (
        Member("rigid_nominal", terrain_params=_rigid(0.5)),
        Member("rigid_soft_light", terrain_params=_rigid(0.4, 3.0e3, 3.0e2), mass_scale=0.9, seed=2),
        Member("rigid_stiff_round", terrain_params=_rigid(0.9, 5.0e4, 2.0e3), shell="round", backlash_deg=(0.0, 0.0),
               seed=3),
        Member("rigid_heavy_play_g2", gait="gait2", terrain_params=_rigid(0.6, 2.0e4, 1.0e3), mass_scale=1.1,
               backlash_deg=(8.0, 10.0), shell="round", seed=4),
        Member("rigid_g2_mu08", gait="gait2", terrain_params=_rigid(0.8, 1.0e4, 5.0e2), backlash_deg=(0.0, 3.0),
               seed=5),
        Member("ripples", terrain="heightfield",
               terrain_params=(("heights_m", ripples()), ("cell_m", 0.05), ("mu", 0.7)), seed=6),
        Member("sand_nominal", terrain="sand", terrain_params=_sand(0.3), seed=7),
        Member("sand_soft_round", terrain="sand", terrain_params=_sand(0.15), shell="round", seed=8),
        Member("sand_firm_light", terrain="sand", terrain_params=_sand(1.0, 0.5), mass_scale=0.9, seed=9),
        Member("sand_g2_play", terrain="sand", gait="gait2", terrain_params=_sand(0.3, 0.6), backlash_deg=(8.0, 10.0),
               seed=10),
        Member("sand_heavy", terrain="sand", terrain_params=_sand(0.5), mass_scale=1.1, backlash_deg=(0.0, 2.0),
               seed=11),
    )


#: members every constant is chosen on (one rigid, one sand, of the default robot); the rest are held out
TRAIN = ("rigid_nominal", "sand_nominal")


def description_urdf(member: Member, mesh_name: str) -> str:
    """The URDF of the member as designed, naming ``mesh_name`` as its shell, with each
    joint's nominal play (the middle of the member's range) in a ``<transmission>``."""
    spec = member.designed_spec()
    text = urdf_text(spec, mesh_name)
    play = math.radians(0.5 * (member.backlash_deg[0] + member.backlash_deg[1]))
    trans = "".join(
        f'  <transmission name="{j}_transmission"><type>transmission_interface/SimpleTransmission</type>'
        f'<joint name="{j}"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>'
        f'<actuator name="{j}_servo"><mechanicalReduction>272.5</mechanicalReduction>'
        f"<backlash_rad>{play:.6f}</backlash_rad></actuator></transmission>\n" for j in spec.joint_names)
    return text.replace("</robot>", trans + "</robot>")


def _string_cdr(text: str) -> bytes:
    """std_msgs/msg/String as CDR (little-endian, NUL-terminated)."""
    raw = text.encode("utf-8")
    return b"\x00\x01\x00\x00" + struct.pack("<I", len(raw) + 1) + raw + b"\x00"


def add_robot_description(src: Path, dst: Path, urdf: str) -> Path:
    """Copy the MCAP ``src`` to ``dst`` with a latched ``/robot_description`` message (the
    URDF, published once at the log's first stamp) added."""
    topic = contract.TOPICS["robot_description"]
    with src.open("rb") as fin, dst.open("wb") as fout:
        reader = make_reader(fin)
        writer = Writer(fout, compression=CompressionType.ZSTD)
        header = reader.get_header()
        writer.start(profile=header.profile, library=header.library)
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        first = True
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            if first:
                sid = writer.register_schema(topic.msgtype, "ros2msg", b"string data")
                cid = writer.register_channel(topic.topic, "cdr", sid, {"offered_qos_profiles": "transient_local"})
                writer.add_message(cid, message.log_time, _string_cdr(urdf), message.log_time)
                first = False
            if schema is not None and schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = writer.register_channel(channel.topic, channel.message_encoding,
                                                               schemas.get(channel.schema_id, 0), dict(channel.metadata))
            writer.add_message(channels[channel.id], message.log_time, message.data, message.publish_time)
        for meta in reader.iter_metadata():
            writer.add_metadata(meta.name, dict(meta.metadata))
        writer.finish()
    return dst


def digest(member: Member, duration_s: float, still_s: float) -> str:
    """Short hash of what a member's log depends on."""
    key = json.dumps({"v": FAMILY_VERSION, "m": member.describe(), "d": duration_s, "s": still_s,
                      "h": hashlib.sha256(np.asarray(dict(member.terrain_params).get("heights_m", 0.0)).tobytes())
                      .hexdigest()[:12]}, sort_keys=True, default=str)
    return hashlib.sha256(key.encode()).hexdigest()[:10]


def member_log(member: Member, folder: Path, duration_s: float = DURATION_S, still_s: float = STILL_S) -> Path:
    """The member's log in ``folder`` (generated on first use, then read from there).

    Raises
    ------
    DatasetError
        The trial cannot be run or written.
    """
    folder.mkdir(parents=True, exist_ok=True)
    out = folder / f"{member.name}_{digest(member, duration_s, still_s)}.mcap"
    if out.exists():
        return out
    mesh = folder / f"{out.stem}_shell.obj"
    write_shell_obj(member.designed_spec(), mesh)
    result = generate_trial(member.trial_config(duration_s, still_s))
    tmp = out.with_name(f".{out.name}.plain")
    part = out.with_name(f".{out.name}.part")
    try:
        write_mcap(result.recording, tmp, "png")
        add_robot_description(tmp, part, description_urdf(member, mesh.name))
        part.replace(out)
    finally:
        tmp.unlink(missing_ok=True)
        part.unlink(missing_ok=True)
    return out
