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
