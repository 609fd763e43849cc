"""The built wheel is what a user installs: it must carry the worlds and URDFs and work outside the checkout."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile

import pytest

from conftest import REPO


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """Build the wheel (with build isolation, as a user's pip does) and install it into a bare folder."""
    root = tmp_path_factory.mktemp("wheel")
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", str(REPO), "--no-deps", "-q", "-w", str(root)],
                           capture_output=True, text=True)
    assert build.returncode == 0, build.stderr[-2000:]
    wheel = next(root.glob("apf_testbed-*.whl"))
    target = root / "site"
    install = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target),
                              str(wheel)], capture_output=True, text=True)
    assert install.returncode == 0, install.stderr[-2000:]
    return wheel, target, root


def _outside(installed, *code_or_argv: str) -> subprocess.CompletedProcess:
    _, target, root = installed
    away = root / "elsewhere"
    away.mkdir(exist_ok=True)
    # PYTHONPATH comes before the checkout's editable install, so the wheel's copy is the one imported.
    env = dict(os.environ, PYTHONPATH=str(target))
    return subprocess.run([sys.executable, *code_or_argv], capture_output=True, text=True, cwd=away, env=env)


def test_the_wheel_holds_the_worlds_and_urdfs(installed):
    wheel, _, _ = installed
    names = zipfile.ZipFile(wheel).namelist()
    assert "testbed/worlds/fig5a.yaml" in names and "testbed/worlds/trap.yaml" in names
    assert "testbed/urdf/compact.urdf" in names
    assert {"testbed/worlds/barn/obstacles.csv.gz", "testbed/worlds/barn/reference.csv",
            "testbed/worlds/barn/LICENSE", "testbed/worlds/dynabarn/trajectories.csv.gz",
            "testbed/worlds/dynabarn/worlds.csv", "testbed/worlds/dynabarn/LICENSE"} <= set(names)
    assert not any(n.startswith("tests/") for n in names)


def test_the_installed_copy_lists_and_runs_worlds_outside_the_checkout(installed):
    _, target, _ = installed
    where = _outside(installed, "-c", "import testbed, testbed.scenario.library as l; "
                                      "print(testbed.__file__); print(l.bundled_worlds_dir())")
    assert where.returncode == 0, where.stderr
    assert all(line.startswith(str(target)) for line in where.stdout.split())
    listed = _outside(installed, "-m", "testbed", "worlds")
    assert listed.returncode == 0 and "fig67" in listed.stdout and "trap" in listed.stdout
    run = _outside(installed, "-m", "testbed", "run", "fig5a", "--robot", "compact", "--json")
    assert run.returncode == 0, run.stderr
    assert '"outcome": "goal"' in run.stdout
    barn = _outside(installed, "-m", "testbed", "worlds", "--suite", "barn-test")
    assert barn.returncode == 0 and len(barn.stdout.splitlines()) == 50, barn.stderr
    moving = _outside(installed, "-m", "testbed", "worlds", "--suite", "dynabarn")
    assert moving.returncode == 0 and len(moving.stdout.splitlines()) == 60, moving.stderr
