"""The log's /robot_description: read where the log has it, the built-in spec (said so) where not."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from cobra_twin.datasets.standin_family import add_robot_description
from cobra_twin.ingest import open_trial
from cobra_twin.ingest.robot_description import robot_model
from cobra_twin.model.spec import COBRA
from cobra_twin.model.urdf import urdf_text
from cobra_twin.model.urdf_read import BUILT_IN, FROM_DESCRIPTION


@pytest.fixture(scope="module")
def described(rigid_trial: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The rigid fixture with a latched URDF of a 10 % heavier robot added."""
    heavy = replace(COBRA, module_masses_kg=(0.66,) * 12)
    out = tmp_path_factory.mktemp("described") / "described.mcap"
    return add_robot_description(rigid_trial, out, urdf_text(heavy))


def test_a_log_without_it_falls_back_and_says_so(rigid_trial: Path) -> None:
    trial = open_trial(rigid_trial)
    assert trial.robot_description() is None
    model = robot_model(trial)
    assert model.source == BUILT_IN and model.spec == COBRA
    assert "no /robot_description" in model.notes[0]


def test_the_description_in_the_log_changes_the_spec(rigid_trial: Path, described: Path) -> None:
    trial = open_trial(described)
    assert trial.roles["robot_description"] == "/robot_description"
    model = robot_model(trial)
    assert model.source == FROM_DESCRIPTION
    assert model.spec.total_mass_kg == pytest.approx(7.92)
    assert trial.metadata == open_trial(rigid_trial).metadata  # the copy keeps the rest of the log


def test_a_broken_description_falls_back(rigid_trial: Path, tmp_path: Path) -> None:
    trial = open_trial(add_robot_description(rigid_trial, tmp_path / "broken.mcap", "<robot name='x'>"))
    model = robot_model(trial)
    assert model.source == BUILT_IN and "unusable" in model.notes[0]


def test_the_contact_stage_says_which_body_model_it_used(described: Path) -> None:
    from cobra_twin.estimation.contacts.stage import ContactConfig, body_model, infer_contacts

    trial = open_trial(described)
    est = infer_contacts(trial, ContactConfig(), COBRA, 2.5)
    assert est.thresholds["body_model"]["source"] == FROM_DESCRIPTION
    assert est.thresholds["body_model"]["total_mass_kg"] == pytest.approx(7.92)
    assert body_model(trial, ContactConfig(body="built-in"), COBRA).source == BUILT_IN
