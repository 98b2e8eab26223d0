"""The ament flake8 gate, as every ros2/examples package has it (``colcon test`` runs it).

On a vehicle with ROS from apt, ament_flake8 checks the package with its own configuration
(99 columns, single quotes, google import order).  Where ament_flake8 is not installed (the
PyPI environment of .ci/), flake8 runs with the same rules from setup.cfg.
"""

import os
import subprocess
import sys

import pytest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..'))
PATHS = ['uwmanip_control', 'uwmanip_driver', 'test', 'setup.py']


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    try:
        from ament_flake8.main import main_with_errors
    except ImportError:
        out = subprocess.run([sys.executable, '-m', 'flake8', *PATHS], cwd=ROOT,
                             capture_output=True, text=True)
        assert out.returncode == 0, f'flake8 found problems:\n{out.stdout}{out.stderr}'
        return
    rc, errors = main_with_errors(argv=[os.path.join(ROOT, p) for p in PATHS])
    assert rc == 0, f'Found {len(errors)} code style errors / warnings:\n' + '\n'.join(errors)
