"""Twin profiles: named, versioned, round-trip through YAML, refuse what they cannot use."""

from __future__ import annotations

from pathlib import Path

import pytest

from cobra_twin.errors import ConfigError
from cobra_twin.replay.profile import NOMINAL, TwinProfile, load_profile, save_profile
from cobra_twin.sim.servo_emulation import PidServo


def test_nominal_is_the_papers_twin() -> None:
    p = load_profile("nominal")
    assert p is NOMINAL and p.servo == "pid"
    assert isinstance(p.servo_emulator(), PidServo)
    rigid = p.terrain("rigid")
    assert rigid.info()["mu"] == 0.5 and rigid.info()["stiffness_n_per_m"] == 1.0e4


def test_profile_round_trips_through_yaml(tmp_path: Path) -> None:
    prof = TwinProfile(name="lab", version=3, servo="geared").with_params(backlash_deg=6.5, sand_zeta=0.4,
                                                                          rigid_mu=0.45)
    path = save_profile(prof, tmp_path / "sub" / "lab.yaml")
    back = load_profile(path)
    assert back == prof
    assert back.terrain("sand").info()["zeta"] == pytest.approx(0.4)
    servo = back.servo_emulator()
    assert servo.draw.backlash_rad.shape == (11,)  # type: ignore[attr-defined]


@pytest.mark.parametrize("text, match", [
    ("profile: other/1\nname: x\n", "is not"),
    ("profile: cobra-twin/twin-profile/1\nname: x\nparams: {nope: 1}\n", "unknown twin parameters"),
    ("profile: cobra-twin/twin-profile/1\nname: x\nparams: {backlash_deg: -1}\n", "backlash_deg"),
    ("profile: cobra-twin/twin-profile/1\nname: x\nservo: magic\n", "servo"),
    ("[1, 2]\n", "mapping"),
])
def test_bad_profiles_are_refused(tmp_path: Path, text: str, match: str) -> None:
    f = tmp_path / "p.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_profile(f)


def test_unknown_name_says_how_to_make_one() -> None:
    with pytest.raises(ConfigError, match="cobra-twin calibrate"):
        load_profile("no-such-profile")
