"""The log's /robot_description: read where the log has it, the built-in spec (said so) where not."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from cobra_twin.datasets.standin_family import add_robot_description
from cobra_twin.ingest import Trial, open_trial
from cobra_twin.ingest.robot_description import robot_model
from cobra_twin.model.spec import COBRA
from cobra_twin.model.urdf import urdf_text
from cobra_twin.model.urdf_read import BUILT_IN, FROM_DESCRIPTION


@pytest.fixture(scope="module")
def described(rigid_trial: Path, tmp_path_factory: pytest.TempPathFactory) -> Trial:
    """The rigid fixture with a latched URDF of a 10 % heavier robot added, opened."""
    heavy = replace(COBRA, module_masses_kg=(0.66,) * 12)
    out = tmp_path_factory.mktemp("described") / "described.mcap"
    return open_trial(add_robot_description(rigid_trial, out, urdf_text(heavy)))


def test_a_log_without_it_falls_back_and_says_so(rigid_trial: Path) -> None:
    trial = open_trial(rigid_trial)
    assert trial.robot_description() is None
    model = robot_model(trial)
    assert model.source == BUILT_IN and model.spec == COBRA
    assert "no /robot_description" in model.notes[0]


def test_the_description_in_the_log_changes_the_spec(described: Trial) -> None:
    assert described.roles["robot_description"] == "/robot_description"
    model = robot_model(described)
    assert model.source == FROM_DESCRIPTION
    assert model.spec.total_mass_kg == pytest.approx(7.92)
    assert described.metadata["terrain"] == "rigid"  # the copy keeps the rest of the log


class _Described:
    """What robot_model reads of a trial: its roles, source and description text."""

    def __init__(self, text: str, source: Path) -> None:
        self.roles: dict[str, Any] = {"robot_description": "/robot_description"}
        self.source = str(source)
        self._text = text

    def robot_description(self) -> str:
        return self._text


def test_a_broken_description_falls_back(tmp_path: Path) -> None:
    model = robot_model(_Described("<robot name='x'>", tmp_path))
    assert model.source == BUILT_IN and "unusable" in model.notes[0]
    assert robot_model(_Described(urdf_text(COBRA), tmp_path)).source == FROM_DESCRIPTION


def test_the_contact_stage_says_which_body_model_it_used(described: Trial) -> None:
    from cobra_twin.estimation.contacts.stage import ContactConfig, body_model, infer_contacts

    est = infer_contacts(described, ContactConfig(), COBRA, 2.5)
    assert est.thresholds["body_model"]["source"] == FROM_DESCRIPTION
    assert est.thresholds["body_model"]["total_mass_kg"] == pytest.approx(7.92)
    assert body_model(described, ContactConfig(body="built-in"), COBRA).source == BUILT_IN


def test_the_contact_stage_ships_the_guarded_play_fit_and_the_junction_model(described: Trial) -> None:
    """The play fit with its guard and the junction model as shipped. The session's trial starts
    moving at once, so the guard has no still start to judge the ground by and keeps the first
    pass, and says so."""
    from cobra_twin.estimation.contacts.detect import shipped_play_fit
    from cobra_twin.estimation.contacts.stage import ContactConfig, body_model, detector_params, infer_contacts

    body = body_model(described, ContactConfig(), COBRA)
    assert shipped_play_fit().items() <= detector_params(ContactConfig(), described, body).items()
    assert "play_fit_gap_m" not in detector_params(ContactConfig(play_fit=False), described, body)
    # the junction model on the rigid ground the trial names (it acts only on a round shell)
    assert detector_params(ContactConfig(), described, body)["isolation"].junction_margin_m == 0.002
    assert "isolation" not in detector_params(ContactConfig(junction=False), described, body)
    thr = infer_contacts(described, ContactConfig(), COBRA, 2.5).thresholds
    assert thr["play_fit_gap_m"] == 0.005 and thr["play_fit_guard"] == 0.012
    assert thr["play_fit_fell_back"] is True and thr["still_start_straight"] is False
