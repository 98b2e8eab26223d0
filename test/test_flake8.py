"""The ament flake8 gate, as every ros2/examples package has it (``colcon test`` runs it).

On a vehicle with ROS from apt, ament_flake8 checks the package with its own configuration
(99 columns, single quotes, google import order).  Where ament_flake8 is not installed (the
PyPI environment of .ci/), flake8 runs with the same rules from setup.cfg.
"""

import os
import subprocess
import sys

import pytest

import lint_cache

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..'))
PATHS = ['uwmanip_control', 'uwmanip_driver', 'test', 'launch', 'setup.py']


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    try:
        from ament_flake8.main import main_with_errors
    except ImportError:
        with open(os.path.join(ROOT, 'setup.cfg')) as f:
            settings = [f.read(), *lint_cache.versions(
                'flake8', 'pycodestyle', 'pyflakes', 'flake8-quotes', 'flake8-import-order',
                'flake8-builtins', 'flake8-comprehensions', 'flake8-blind-except')]
        files = lint_cache.unchecked('flake8', settings, PATHS)
        if files:
            out = subprocess.run([sys.executable, '-m', 'flake8', *files], cwd=ROOT,
                                 capture_output=True, text=True)
            assert out.returncode == 0, f'flake8 found problems:\n{out.stdout}{out.stderr}'
            lint_cache.passed('flake8', settings, files)
        return
    rc, errors = main_with_errors(argv=[os.path.join(ROOT, p) for p in PATHS])
    assert rc == 0, f'Found {len(errors)} code style errors / warnings:\n' + '\n'.join(errors)
