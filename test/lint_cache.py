"""Which files a style gate still has to check: those not passed with the same text before.

flake8's and pydocstyle's findings depend on a file's own text and the gate's settings
only, so a file that passed once passes again until either changes.  The gates of the
PyPI environment (test_flake8.py, test_pep257.py) check only the files not in the cache of
passes and add the ones that pass; a fresh clone (CI) checks every file.  ament's linters,
where installed (``colcon test``), always check every file.
"""

import hashlib
import json
import os
from typing import Iterable, List, Sequence

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..'))
CACHE = os.path.join(ROOT, '.lint_cache')


def python_files(paths: Sequence[str]) -> List[str]:
    """Return the .py files under ``paths`` (relative to the repository), sorted."""
    out = []
    for path in paths:
        full = os.path.join(ROOT, path)
        if os.path.isfile(full):
            out.append(path)
            continue
        for folder, dirs, files in os.walk(full):
            dirs[:] = sorted(d for d in dirs if d != '__pycache__')
            out += [os.path.relpath(os.path.join(folder, f), ROOT) for f in files
                    if f.endswith('.py')]
    return sorted(out)


def _key(gate: str, settings: Iterable[str], path: str) -> str:
    digest = hashlib.sha256(gate.encode())
    for item in settings:
        digest.update(item.encode())
    with open(os.path.join(ROOT, path), 'rb') as f:
        digest.update(f.read())
    return digest.hexdigest()


def _load(gate: str) -> set:
    try:
        with open(os.path.join(CACHE, f'{gate}.json')) as f:
            return set(json.load(f))
    except (OSError, ValueError):
        return set()


def versions(*packages: str) -> List[str]:
    """Return 'name version' of each installed package: a new linter checks everything."""
    from importlib import metadata
    out = []
    for name in packages:
        try:
            out.append(f'{name} {metadata.version(name)}')
        except metadata.PackageNotFoundError:
            out.append(f'{name} -')
    return out


def unchecked(gate: str, settings: Sequence[str], paths: Sequence[str]) -> List[str]:
    """Return the files of ``paths`` whose text has not passed ``gate`` with ``settings``."""
    passed = _load(gate)
    return [p for p in python_files(paths) if _key(gate, settings, p) not in passed]


def passed(gate: str, settings: Sequence[str], files: Sequence[str]) -> None:
    """Remember that ``files`` passed ``gate`` with ``settings`` as their text is now."""
    keys = _load(gate) | {_key(gate, settings, p) for p in files}
    os.makedirs(CACHE, exist_ok=True)
    tmp = os.path.join(CACHE, f'{gate}.json.tmp')
    with open(tmp, 'w') as f:
        json.dump(sorted(keys), f)
    os.replace(tmp, os.path.join(CACHE, f'{gate}.json'))
