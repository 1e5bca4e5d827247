"""The import contracts of ``pyproject.toml`` hold, and the sibling-cycle one has teeth."""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")


def _lint(config: Path, cwd: Path, pythonpath: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(pythonpath)}
    return subprocess.run([str(LINT_IMPORTS), "--config", str(config), "--no-cache"],
                          cwd=cwd, env=env, capture_output=True, text=True, timeout=120, check=False)


def test_the_package_keeps_its_import_contracts() -> None:
    done = _lint(ROOT / "pyproject.toml", ROOT, ROOT)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "0 broken" in done.stdout


def test_sibling_cycle_behind_a_function_level_import_is_caught(tmp_path: Path) -> None:
    """The terrain/sand shape that the contract exists for: one side imports lazily."""
    contracts = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]
    (acyclic,) = [c for c in contracts if c["type"] == "acyclic_siblings"]
    assert acyclic["ancestors"] == ["cobra_twin"]
    pkg = tmp_path / "toy" / "sim"
    pkg.mkdir(parents=True)
    (tmp_path / "toy" / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "ground.py").write_text("X = 1\n")
    (pkg / "sand.py").write_text("from toy.sim.terrain import Y\n")
    (pkg / "terrain.py").write_text(
        "from toy.sim.ground import X\nY = X\n\n\ndef make():\n    from toy.sim.sand import Y\n    return Y\n")
    config = tmp_path / "importlinter.toml"
    config.write_text(
        '[tool.importlinter]\nroot_package = "toy"\n\n[[tool.importlinter.contracts]]\n'
        f'name = "{acyclic["name"]}"\ntype = "acyclic_siblings"\nancestors = ["toy"]\n')
    done = _lint(config, tmp_path, tmp_path)
    assert done.returncode == 1, done.stdout + done.stderr
    assert "No cycles are allowed in toy.sim" in done.stdout
    # the cure applied to terrain/sand: the shared piece in a third module, no cycle left
    (pkg / "sand.py").write_text("from toy.sim.ground import X\nY = X\n")
    done = _lint(config, tmp_path, tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
