"""Code style, as ament_flake8 checks it (config in setup.cfg [flake8])."""

from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parent.parent


def test_flake8_clean():
    result = subprocess.run([sys.executable, '-m', 'flake8', 'rover_control', 'rover_sim',
                             'test', 'launch', 'setup.py'], cwd=ROOT, capture_output=True,
                            text=True)
    assert result.returncode == 0, result.stdout + result.stderr
