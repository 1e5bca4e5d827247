"""The CLI frame: version, help, and the one place errors become one-line messages."""

from __future__ import annotations

import argparse
import sys
import types
from pathlib import Path

import pytest

from cobra_twin import __version__, cli
from cobra_twin.errors import CobraTwinError, IngestError


def test_version_prints_package_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"cobra-twin {__version__}"


def test_no_verb_prints_help_and_fails(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main([]) == 2
    assert "usage: cobra-twin" in capsys.readouterr().out


def _fake_verb_module(exc: BaseException) -> types.ModuleType:
    mod = types.ModuleType("cobra_twin_test_fake_verb")

    def run(args: argparse.Namespace) -> int:
        raise exc

    def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
        sub.add_parser("boom").set_defaults(func=run)

    mod.register = register  # type: ignore[attr-defined]
    return mod


@pytest.mark.parametrize(
    ("exc", "code"),
    [(CobraTwinError("bad value 3, limit 2"), 2), (IngestError("topic /x: truncated"), 3)],
)
def test_errors_become_one_line_and_exit_code(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], exc: CobraTwinError, code: int
) -> None:
    monkeypatch.setitem(sys.modules, "cobra_twin_test_fake_verb", _fake_verb_module(exc))
    monkeypatch.setattr(cli, "_VERB_MODULES", ("cobra_twin_test_fake_verb",))
    assert cli.main(["boom"]) == code
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err == f"cobra-twin boom: error: {exc}\n"


def test_an_unexpected_error_is_one_line_with_a_hint(monkeypatch: pytest.MonkeyPatch,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setitem(sys.modules, "cobra_twin_test_fake_verb", _fake_verb_module(KeyError("imu")))
    monkeypatch.setattr(cli, "_VERB_MODULES", ("cobra_twin_test_fake_verb",))
    assert cli.main(["boom"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "internal error: KeyError" in err[0] and "--debug" in err[0]


def test_debug_shows_the_traceback(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "cobra_twin_test_fake_verb", _fake_verb_module(ZeroDivisionError()))
    monkeypatch.setattr(cli, "_VERB_MODULES", ("cobra_twin_test_fake_verb",))
    with pytest.raises(ZeroDivisionError):
        cli.main(["--debug", "boom"])


def test_a_closed_stdout_is_not_an_error(shared_data: Path) -> None:
    import subprocess

    bag = shared_data / "evo" / "ROS_example.bag"
    proc = subprocess.run(f"'{sys.executable}' -m cobra_twin inspect '{bag}' | head -1", shell=True,
                          capture_output=True, text=True, timeout=120)
    assert proc.stdout.count("\n") == 1
    assert "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr

