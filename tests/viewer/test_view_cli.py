"""`cobra-twin view`: its help, and --spawn where there is no display (one line, no traceback)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from cobra_twin.cli import main


def test_help_explains_targets_and_sinks(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        main(["view", "--help"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    for needle in ("LOG_OR_RESULT", "--save", "--spawn", "--connect", "/hw", "/sim", "blueprint", "--image-hz"):
        assert needle in out, needle


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the display check is Linux's (DISPLAY / WAYLAND_DISPLAY)")
def test_spawn_without_a_display_is_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    (tmp_path / "metrics.json").write_text("{}", encoding="utf-8")
    assert main(["view", str(tmp_path), "--spawn"]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("cobra-twin view: error: --spawn cannot open a viewer here: no display")
    assert "--save" in lines[0]


def test_connect_to_nothing_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "metrics.json").write_text("{}", encoding="utf-8")
    assert main(["view", str(tmp_path), "--connect", "127.0.0.1:1"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "no viewer listens at 127.0.0.1:1" in err, err
