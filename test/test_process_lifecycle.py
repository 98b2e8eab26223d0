"""The executables as processes: remapping renames only the node, and every stop by SIGINT
or SIGTERM ends with exit code 0 after the safe stop, never a traceback.

Each executable is started and signalled ``ROUNDS`` times while a mock arm and a trajectory
stream at 1 kHz / 100 Hz in the same domain, so the signal lands while callbacks run.
"""

import os
import random
import signal
import time

import pytest

from ros_harness import Harness, Proc, ros2_run_env

ROUNDS = int(os.environ.get('UWMANIP_SIGNAL_ROUNDS', '50'))
PARALLEL = 2  # processes signalled at once (2 cores)
EXECUTABLES = ('controller', 'mock_hardware', 'serial_driver', 'trajectory')


def _args(exe: str, i: int):
    """Arguments that keep round i's process apart from the background stack."""
    args = ['--ros-args', '-r', f'__node:={exe}_sig{i}']
    if exe == 'mock_hardware':
        args += ['-r', f'__ns:=/sig{i}']
    if exe == 'serial_driver':
        args += ['-p', f'port:=/nonexistent/uwmanip_sig{i}']
    return args


@pytest.fixture(scope='module')
def stack(install, tmp_path_factory):
    """A mock arm (real time) and a trajectory node streaming in a domain of their own."""
    from conftest import next_domain_id
    domain = next_domain_id()
    lib = install / 'uwmanip' / 'lib' / 'uwmanip'
    env = ros2_run_env(install, domain)
    procs = [Proc([str(lib / name)], env) for name in ('mock_hardware', 'trajectory')]
    assert all(p.ready.wait(30.0) for p in procs), [p.output for p in procs]
    yield lib, env, domain
    for p in procs:
        p.stop(signal.SIGINT)


@pytest.mark.parametrize('exe', EXECUTABLES)
def test_every_sigint_and_sigterm_ends_with_exit_code_0(stack, exe):
    lib, env, _ = stack
    rng = random.Random(exe)
    failures = []
    done = 0
    while done < ROUNDS:
        batch = range(done, min(ROUNDS, done + PARALLEL))
        procs = [(i, Proc([str(lib / exe)] + _args(exe, i), env)) for i in batch]
        for i, p in procs:
            assert p.ready.wait(30.0), f'{exe} round {i} never came up:\n{p.output}'
        time.sleep(rng.uniform(0.0, 0.3))  # land the signal at different moments
        for i, p in procs:
            signum = signal.SIGINT if i % 2 == 0 else signal.SIGTERM
            rc = p.stop(signum)
            if rc != 0 or 'Traceback' in p.output:
                failures.append(f'round {i} ({signal.Signals(signum).name}): rc {rc}\n'
                                f'{p.output[-2000:]}')
        done += len(procs)
    assert not failures, f'{len(failures)} of {ROUNDS} stops failed:\n' + '\n'.join(failures)


@pytest.fixture(scope='module')
def quiet_domain():
    """A domain of its own for the remap tests, one after the other.

    This process's own participant never joins the one where the signal tests started and
    stopped 200 processes (a stale Fast DDS shared-memory port there once hung a
    participant of this process, by inference from a CI run that stopped here).
    """
    from conftest import next_domain_id
    return next_domain_id()


@pytest.mark.parametrize('exe', EXECUTABLES)
def test_node_and_namespace_remaps_rename_only_that_node(stack, exe, quiet_domain):
    lib, env, _ = stack
    domain = quiet_domain
    env = dict(env, ROS_DOMAIN_ID=str(domain))
    args = ['--ros-args', '-r', '__node:=renamed', '-r', '__ns:=/remapped']
    if exe == 'serial_driver':
        args += ['-p', 'port:=/nonexistent/uwmanip_remap']
    p = Proc([str(lib / exe)] + args, env)
    h = Harness(domain)
    try:
        assert p.ready.wait(30.0), p.output
        probe = h.node('probe')
        deadline = time.monotonic() + 10.0
        names = []
        while time.monotonic() < deadline:
            names = probe.get_node_names_and_namespaces()
            if ('renamed', '/remapped') in names:
                break
            h.spin_for(0.1)
        ours = [(n, ns) for n, ns in names if ns == '/remapped']
        assert ('renamed', '/remapped') in ours, names
        # exactly one node carries the name; a hot-path helper is named after it
        assert [n for n, _ in ours].count('renamed') == 1, ours
        assert all(n == 'renamed' or n.startswith('renamed_') for n, _ in ours), ours
    finally:
        h.close()
        rc = p.stop(signal.SIGINT)
    assert rc == 0, p.output


@pytest.mark.parametrize('mode', ['executor', 'events'])
def test_the_public_hot_path_backends_stop_cleanly_too(stack, mode):
    lib, env, _ = stack
    env = dict(env, UWMANIP_HOT_PATH=mode)
    for i, signum in enumerate((signal.SIGINT, signal.SIGTERM, signal.SIGINT, signal.SIGTERM)):
        p = Proc([str(lib / 'controller'), '--ros-args', '-r', f'__node:=ctrl_{mode}{i}'], env)
        assert p.ready.wait(30.0), p.output
        rc = p.stop(signum)
        assert rc == 0 and 'Traceback' not in p.output, p.output
