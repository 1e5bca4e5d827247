"""A CobraSpec from a robot's URDF (the log's ``/robot_description``, contract v1.1).

Read from the URDF, each where it is present: module masses (``<inertial><mass>``), the
principal inertia of the first body module, the module length (the joint origins along the
chain), the joint axes (pitch about y, yaw about z) and limits, and the shell: a
``<cylinder>`` collision is the round shell; a ``<mesh>`` collision is read where its file
can be found (relative to ``base_dir``, e.g. the log's folder) and gives the radius (largest
distance of a vertex from the body axis) and the flat underside (radius less the depth of the
lowest vertex). Servo play comes from a ``<transmission>``'s actuator ``<backlash_rad>``
(COBRA's extension; standard parsers ignore it). Anything absent keeps the fallback spec's
value, and :class:`RobotModel` says which parts came from where.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from cobra_twin.errors import ModelError
from cobra_twin.model.spec import COBRA, CobraSpec, JointAxis

#: flat underside of the round shell as the twin builds it (its shell is a 24-gon with the
#: lowest vertex cut by this much: a round hull within the polygon's own facets)
ROUND_SHELL_CUT_M = 5.0e-4
#: source labels of :class:`RobotModel`
FROM_DESCRIPTION = "robot_description"
BUILT_IN = "built-in COBRA spec"


@dataclass(frozen=True)
class RobotModel:
    """The body model a stage uses, and where it came from.

    Attributes
    ----------
    spec : the robot.
    backlash_rad : servo play the description names (mean over joints), or None.
    source : :data:`FROM_DESCRIPTION` or :data:`BUILT_IN`.
    notes : what was read and what fell back, one line each.
    """

    spec: CobraSpec
    backlash_rad: float | None
    source: str
    notes: tuple[str, ...] = ()

    def describe(self) -> dict[str, object]:
        """Plain values for a result's metrics: source, masses, shell, backlash, notes."""
        s = self.spec
        return {"source": self.source, "total_mass_kg": s.total_mass_kg, "module_length_m": s.module_length_m,
                "diameter_m": s.diameter_m, "flat_bottom_cut_m": s.flat_bottom_cut_m,
                "backlash_deg": None if self.backlash_rad is None else math.degrees(self.backlash_rad),
                "notes": list(self.notes)}


def built_in(reason: str, fallback: CobraSpec = COBRA) -> RobotModel:
    """The fallback model, with the reason it is used."""
    return RobotModel(fallback, None, BUILT_IN, (reason,))


def _floats(text: str | None, n: int) -> list[float]:
    vals = [float(v) for v in (text or "").split()]
    return vals if len(vals) == n else [0.0] * n


def _attr(el: ET.Element, tag: str, key: str) -> str | None:
    """Attribute ``key`` of ``el``'s child ``tag``, or None."""
    child = el.find(tag)
    return None if child is None else child.get(key)


def _links(root: ET.Element) -> dict[str, ET.Element]:
    return {el.get("name", ""): el for el in root.findall("link")}


def _child(joint: ET.Element, tag: str) -> str:
    el = joint.find(tag)
    return "" if el is None else el.get("link", "")


def _chain(root: ET.Element) -> tuple[str, list[ET.Element]]:
    """The base link and the revolute joints from it down the chain, in order."""
    joints = [j for j in root.findall("joint") if j.get("type") in ("revolute", "continuous")]
    by_parent = {_child(j, "parent"): j for j in joints}
    children = {_child(j, "child") for j in joints}
    roots = [p for p in by_parent if p not in children]
    if len(roots) != 1:
        raise ModelError(f"the URDF's revolute joints form {len(roots)} chains; a snake has one")
    out: list[ET.Element] = []
    link = roots[0]
    while link in by_parent and len(out) <= len(joints):
        out.append(by_parent[link])
        link = _child(by_parent[link], "child")
    return roots[0], out


def _mass(link: ET.Element | None) -> float | None:
    el = None if link is None else link.find("inertial/mass")
    return None if el is None else float(el.get("value", "nan"))


def _shell(link: ET.Element | None, base_dir: Path | None, notes: list[str]) -> tuple[float, float] | None:
    """(radius, flat cut) of a link's collision shell, or None when it cannot be read."""
    geom = None if link is None else link.find("collision/geometry")
    if geom is None:
        return None
    cyl = geom.find("cylinder")
    if cyl is not None:
        notes.append("shell: round (collision cylinder)")
        return float(cyl.get("radius", "nan")), ROUND_SHELL_CUT_M
    mesh = geom.find("mesh")
    name = "" if mesh is None else mesh.get("filename", "")
    path = Path(name) if Path(name).is_absolute() or base_dir is None else base_dir / name
    if not name or name.startswith("package://") or not path.is_file():
        notes.append(f"shell: mesh {name!r} not found{'' if base_dir is None else f' beside {base_dir}'}; "
                     "built-in shell kept")
        return None
    verts = np.array([[float(x) for x in ln.split()[1:4]] for ln in path.read_text(encoding="utf-8").splitlines()
                      if ln.startswith("v ")])
    if verts.size == 0:
        notes.append(f"shell: mesh {path.name} has no vertices; built-in shell kept")
        return None
    radius = float(np.hypot(verts[:, 1], verts[:, 2]).max())
    cut = radius + float(verts[:, 2].min())
    notes.append(f"shell: mesh {path.name}, radius {radius * 1000:.1f} mm, flat cut {cut * 1000:.1f} mm")
    return radius, max(cut, ROUND_SHELL_CUT_M)


def _backlash(root: ET.Element) -> float | None:
    vals = [float(el.text) for el in root.iter("backlash_rad") if el.text and el.text.strip()]
    return float(np.mean(vals)) if vals else None


def spec_from_urdf(text: str, base_dir: Path | None = None, fallback: CobraSpec = COBRA) -> RobotModel:
    """The robot a URDF describes (see module doc), over ``fallback`` for what it leaves out.

    Raises
    ------
    ModelError
        The text is not a URDF of one serial chain, or what it gives is not a valid robot
        (a mass not positive, fewer than two modules).
    """
    try:
        root = ET.fromstring(text)
    except ET.ParseError as err:
        raise ModelError(f"the robot description is not valid XML ({err}); fix the URDF or drop the topic") from err
    if root.tag != "robot":
        raise ModelError(f"the robot description's root is <{root.tag}>, not <robot>")
    base, joints = _chain(root)
    links = _links(root)
    names = [base] + [_child(j, "child") for j in joints]
    notes: list[str] = [f"robot {root.get('name', '?')!r}: {len(names)} links, {len(joints)} joints"]
    masses = [_mass(links.get(n)) for n in names]
    kw: dict[str, object] = {"n_modules": len(names)}
    if all(m is not None for m in masses):
        kw["module_masses_kg"] = tuple(float(m) for m in masses)  # type: ignore[arg-type]
        notes.append(f"masses: {sum(masses):.3f} kg in all")  # type: ignore[arg-type]
    else:
        kw["module_masses_kg"] = (float(np.mean(fallback.module_masses_kg)),) * len(names)
        notes.append("masses: missing on some links; the built-in module mass kept")
    xs = [abs(_floats(_attr(j, "origin", "xyz"), 3)[0]) for j in joints]
    if len(xs) >= 2 and xs[1] > 0:
        kw["length_m"] = xs[1] * len(names)
    axes: list[JointAxis] = ["pitch" if abs(_floats(_attr(j, "axis", "xyz") or "0 0 1", 3)[1]) > 0.5 else "yaw"
                             for j in joints]
    kw["joint_axes"] = tuple(axes)
    lim = [j.find("limit") for j in joints]
    if all(el is not None and el.get("upper") for el in lim):
        kw["joint_limit_rad"] = min(abs(float(el.get("upper", "0"))) for el in lim)  # type: ignore[union-attr]
    shell = _shell(links.get(names[1] if len(names) > 1 else names[0]), base_dir, notes)
    if shell is not None:
        kw["diameter_m"], kw["flat_bottom_cut_m"] = 2.0 * shell[0], shell[1]
    try:
        spec = replace(fallback, **kw)  # type: ignore[arg-type]
    except (ModelError, TypeError, ValueError) as err:
        raise ModelError(f"the robot description gives no valid COBRA model: {err}") from err
    backlash = _backlash(root)
    notes.append("backlash: " + ("not given" if backlash is None else f"{math.degrees(backlash):.1f} deg"))
    return RobotModel(spec, backlash, FROM_DESCRIPTION, tuple(notes))
