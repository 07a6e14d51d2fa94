"""The standard ROS Python lint checks (flake8 and pep257) over the whole package."""

import pathlib
import subprocess
import sys

REPO = pathlib.Path(__file__).resolve().parent.parent
TARGETS = ['wethair_ros', 'test', 'docs/scripts', 'docs/experiments', 'setup.py']


def run(module, *args):
    result = subprocess.run([sys.executable, '-m', module, *args], cwd=REPO,
                            capture_output=True, text=True)
    return result.returncode, result.stdout + result.stderr


def test_flake8():
    code, out = run('flake8', *TARGETS)
    assert code == 0, out


def test_pep257():
    code, out = run('pydocstyle', 'wethair_ros', 'docs/scripts', 'docs/experiments', 'setup.py')
    assert code == 0, out
