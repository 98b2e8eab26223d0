"""The study tools without their extras (numba, matplotlib, rosbags): one line, exit 2.

The nodes need none of them (``test_package_xml``); a study command that does says, in one
line, what to install.  The extras are hidden here as a missing package is: importing it
fails.
"""

import importlib
import sys

import pytest


@pytest.mark.parametrize('module, argv, hidden', [
    ('analyze', ['some_bag'], 'rosbags'),
    ('analyze', ['some_bag', '--plot', 'out'], 'matplotlib'),
    ('experiment', [], 'rosbags'),
    ('demo', [], 'rosbags'),
    ('demo', [], 'matplotlib'),
    ('sim', ['compare', '--plot', 'out'], 'matplotlib'),
])
def test_a_study_command_without_its_extra_says_what_to_install_and_exits_2(
        module, argv, hidden, monkeypatch, capsys, tmp_path):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setitem(sys.modules, hidden, None)  # `import <hidden>` raises ImportError
    main = importlib.import_module(f'uwmanip_control.study.{module}').main
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert f'needs {hidden}' in err[0] and "pip install 'uwmanip[study]'" in err[0], err
    assert not list(tmp_path.iterdir())  # refused before doing anything


def test_the_study_runs_its_numba_engine_as_plain_python_without_numba():
    """numba only makes it fast: the same source runs without it (UWMANIP_NO_JIT)."""
    import subprocess
    out = subprocess.run([sys.executable, '-c', (
        'import sys; sys.modules["numba"] = None\n'
        'from uwmanip_control.study import engine\n'
        'assert not engine.JIT\n'
        'print("plain")')], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and 'plain' in out.stdout, out.stderr
