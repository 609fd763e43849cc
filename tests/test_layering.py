"""Planners are plain code that never touches the physics engine."""

from __future__ import annotations

import subprocess
import sys

from conftest import REPO


def test_planners_never_import_pybullet():
    code = ("import sys, planners.apf, planners.rrtstar, planners.pursuit, planners.field, planners.base; "
            "from planners.catalogue import planner_registry; planner_registry(); "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('pybullet', 'pybullet_utils', 'testbed')))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=True)
    assert proc.stdout.strip() == "[]"


def test_importing_the_testbed_does_no_work():
    code = "import sys, testbed.cli, testbed.scenario.world; print('pybullet' in sys.modules, 'ompl' in sys.modules)"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=True)
    assert proc.stdout.strip() == "False False" and proc.stderr == ""


def _lint_imports(root) -> subprocess.CompletedProcess:
    import os

    tool = os.path.join(os.path.dirname(sys.executable), "lint-imports")
    env = {**os.environ, "PYTHONPATH": str(root)}
    return subprocess.run([tool, "--no-cache"], capture_output=True, text=True, cwd=root, env=env)


def test_the_import_contracts_hold():
    proc = _lint_imports(REPO)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Contracts: 2 kept, 0 broken." in proc.stdout


def test_the_contracts_catch_an_upward_import_and_pybullet_in_a_planner(tmp_path):
    import shutil

    for name in ("testbed", "planners"):
        shutil.copytree(REPO / name, tmp_path / name, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(REPO / "pyproject.toml", tmp_path)
    sim = tmp_path / "testbed" / "sim" / "__init__.py"
    sim.write_text(sim.read_text() + "\nfrom testbed.reporting import plots  # an upward import\n")
    (tmp_path / "planners" / "leak.py").write_text("import pybullet\n")
    proc = _lint_imports(tmp_path)
    assert proc.returncode == 1 and "Contracts: 0 kept, 2 broken." in proc.stdout, proc.stdout
    assert "testbed.sim is not allowed to import testbed.reporting" in proc.stdout
    assert "planners.leak -> pybullet" in proc.stdout
