"""The ament pep257 gate (docstring style), as every ros2/examples package has it.

ament_pep257 where it is installed (ROS from apt); elsewhere pydocstyle with the same
convention (pep257) and ament's default ignores (D100-D107: missing docstrings).
"""

import os
import subprocess
import sys

import pytest

import lint_cache

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..'))
PATHS = ['uwmanip_control', 'uwmanip_driver', 'test', 'launch']


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    try:
        from ament_pep257.main import main
    except ImportError:
        options = ['--convention=pep257', '--add-ignore=D100,D101,D102,D103,D104,D105,D106,D107']
        files = lint_cache.unchecked('pep257', options + lint_cache.versions('pydocstyle'),
                                     PATHS)
        if files:
            out = subprocess.run([sys.executable, '-m', 'pydocstyle', *options, *files],
                                 cwd=ROOT, capture_output=True, text=True)
            assert out.returncode == 0, f'docstring problems:\n{out.stdout}{out.stderr}'
            lint_cache.passed('pep257', options + lint_cache.versions('pydocstyle'), files)
        return
    rc = main(argv=[os.path.join(ROOT, p) for p in PATHS])
    assert rc == 0, 'Found code style errors / warnings'
