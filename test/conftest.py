"""Test-suite guards and shared fixtures.

The suite refuses to run unless DDS discovery is confined to this machine and a domain ID is
chosen: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and ROS_DOMAIN_ID must both be set (the
project's scripts in .ci/ set them).  Each node test then takes its own domain ID above the
chosen one, so tests never hear each other.
"""

import collections
import itertools
import os
import subprocess
import sys
import warnings

import pytest

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), '..'))
_REQUIRED = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}


def pytest_configure(config):
    if os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') != 'LOCALHOST':
        raise pytest.UsageError(
            'refusing to run: set ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST so DDS stays on '
            'loopback (use .ci/test, which sets it)')
    domain = os.environ.get('ROS_DOMAIN_ID', '')
    if not domain.isdigit() or not 0 <= int(domain) <= 101:
        raise pytest.UsageError(
            'refusing to run: set ROS_DOMAIN_ID to an integer in [0, 101] for this run '
            '(use .ci/test, which picks one)')


# Fixtures that bring DDS up (a domain of their own), or build and install the package (the
# executables colcon installs, a pip install): a test using one is marked ``ros``;
# ``pytest -m "not ros"`` is the fast tier without them.
ROS_FIXTURES = {'domain_id', 'install', 'pip_site'}


def pytest_collection_modifyitems(config, items):
    for item in items:
        if ROS_FIXTURES & set(getattr(item, 'fixturenames', ())):
            item.add_marker(pytest.mark.ros)


_BASE = int(os.environ.get('ROS_DOMAIN_ID', '0') or 0)
# pytest-xdist's workers (-n N) take every N-th domain, so no two of them share one.
_WORKER = int(os.environ.get('PYTEST_XDIST_WORKER', 'gw0')[2:] or 0)
_WORKERS = int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1') or 1)
_IDS = itertools.count(1 + _WORKER, _WORKERS)


# Domains of in-process tests that closed cleanly (the ``harness`` fixture): no process
# of theirs can linger, so a later test may take one once the fresh IDs are spent.
_RECYCLED: collections.deque = collections.deque()


def next_domain_id() -> int:
    """Return a domain ID for one test, distinct from the run's own and from other tests'.

    IDs run upwards from the run's own and wrap within [0, 101] (the range ROS 2 keeps
    clear of Linux's ephemeral ports).  When all 101 are spent, a domain only an in-process
    harness used is given again (oldest first), never one where processes ran: a process
    killed there may have left stale shared-memory ports.
    """
    n = next(_IDS)
    if n <= 101:
        return (_BASE + n) % 102
    if _RECYCLED:
        return _RECYCLED.popleft()
    raise RuntimeError('the suite needs more DDS domains than [0, 101] holds: share one '
                       'between tests that run one after the other')


@pytest.fixture
def domain_id():
    """Give the test a DDS domain of its own; at its end, no process it started runs on."""
    yield next_domain_id()
    harness = sys.modules.get('ros_harness')
    left = harness.Proc.kill_survivors() if harness else []
    if left:
        warnings.warn(f'killed what the test left running: {", ".join(left)}')


@pytest.fixture(scope='session')
def pip_site(tmp_path_factory):
    """Install the package with pip (no dependencies) into a directory of its own; its path."""
    target = tmp_path_factory.mktemp('pip') / 'site'
    done = subprocess.run([sys.executable, '-m', 'pip', 'install', '--no-deps',
                           '--no-build-isolation', '--target', str(target), REPO],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    return target


@pytest.fixture
def harness(domain_id):
    """Yield a ros_harness.Harness in its own context and domain, closed after the test."""
    from ros_harness import Harness
    h = Harness(domain_id)
    yield h
    h.close()
    _RECYCLED.append(domain_id)


@pytest.fixture(scope='session')
def install(tmp_path_factory):
    """Build and install the package with colcon once per session; return the install base."""
    base = tmp_path_factory.mktemp('colcon')
    listed = subprocess.run([sys.executable, '-m', 'colcon', 'list', '--base-paths', REPO],
                            capture_output=True, text=True, check=True).stdout
    assert 'uwmanip' in listed and '(ros.ament_python)' in listed, listed
    cmd = [sys.executable, '-m', 'colcon', '--log-base', str(base / 'log'), 'build',
           '--base-paths', REPO, '--build-base', str(base / 'build'),
           '--install-base', str(base / 'install'), '--event-handlers', 'console_direct-']
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=str(base))
    assert done.returncode == 0, done.stdout + done.stderr
    return base / 'install'
