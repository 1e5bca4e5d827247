"""A CobraSpec from a URDF: masses, length, shell and play read; what is absent falls back."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest

from cobra_twin.errors import ModelError
from cobra_twin.model.spec import COBRA
from cobra_twin.model.urdf import urdf_text, write_shell_obj
from cobra_twin.model.urdf_read import BUILT_IN, FROM_DESCRIPTION, ROUND_SHELL_CUT_M, spec_from_urdf


def test_changed_masses_and_length_change_the_spec() -> None:
    heavy = replace(COBRA, module_masses_kg=(0.66,) * 12, length_m=1.8)
    model = spec_from_urdf(urdf_text(heavy))
    assert model.source == FROM_DESCRIPTION
    assert model.spec.total_mass_kg == pytest.approx(7.92)
    assert model.spec.module_length_m == pytest.approx(0.15)
    assert model.spec.joint_axes == COBRA.joint_axes
    assert model.backlash_rad is None
    # the mesh is not beside it (no base_dir): the shell stays the built-in one, and it says so
    assert model.spec.flat_bottom_cut_m == COBRA.flat_bottom_cut_m
    assert any("not found" in n for n in model.notes)


def test_shell_from_the_mesh_beside_it_and_play_from_the_transmission(tmp_path: Path) -> None:
    spec = replace(COBRA, flat_bottom_cut_m=0.004)
    write_shell_obj(spec, tmp_path / "shell.obj")
    play = ('<transmission name="t"><actuator name="a"><backlash_rad>0.1</backlash_rad></actuator>'
            "</transmission></robot>")
    text = urdf_text(spec, "shell.obj").replace("</robot>", play)
    model = spec_from_urdf(text, tmp_path)
    assert model.spec.flat_bottom_cut_m == pytest.approx(0.004, abs=2e-4)
    assert model.spec.diameter_m == pytest.approx(0.10, abs=1e-4)
    assert model.backlash_rad == pytest.approx(0.1)
    assert math.degrees(model.backlash_rad) == pytest.approx(model.describe()["backlash_deg"])


def test_a_cylinder_collision_is_the_round_shell() -> None:
    text = urdf_text(COBRA).replace('<collision><origin xyz="-0.070833 0.000000 0.000000" rpy="0 0 0"/>'
                                    '<geometry><mesh filename="cobra_shell.obj" scale="1 1 1"/></geometry>',
                                    '<collision><geometry><cylinder radius="0.055" length="0.14"/></geometry>')
    model = spec_from_urdf(text)
    assert model.spec.flat_bottom_cut_m == ROUND_SHELL_CUT_M and model.spec.diameter_m == pytest.approx(0.11)


@pytest.mark.parametrize("text", ["<robot", "<world/>", '<robot name="x"><link name="a"/></robot>'])
def test_not_a_snake_urdf_is_refused(text: str) -> None:
    with pytest.raises(ModelError):
        spec_from_urdf(text)


def test_built_in_label_is_distinct() -> None:
    assert BUILT_IN != FROM_DESCRIPTION
