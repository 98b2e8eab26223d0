"""uwmanip-experiment against a stack of separate processes: the serial chain at 9600 bps.

mock_hardware (firmware on a pty), serial_driver, controller (serial_link.yaml) and
trajectory run as ``ros2 run`` starts them; the experiment runs in another process too.
"""

import json
import os
import signal
import subprocess
import time

import numpy as np
import pytest
from rclpy.parameter_client import AsyncParameterClient
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import JointState

from ros_harness import Harness, Proc, ros2_run_env
from uwmanip_control.core.params import defaults
from uwmanip_control.ros.qos import QOS
from uwmanip_control.study.experiment import ExperimentError, start_point
from uwmanip_control.supervision import trajectory_params
from uwmanip_control.supervision.controller_params import from_yaml

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), '..'))
CONFIG = os.path.join(REPO, 'config')


@pytest.fixture
def serial_stack(install, domain_id, tmp_path):
    lib = install / 'uwmanip' / 'lib' / 'uwmanip'
    env = ros2_run_env(install, domain_id)
    port = str(tmp_path / 'uwarm')
    cmds = [
        [str(lib / 'mock_hardware'), '--ros-args', '-p', f'serial_port:={port}',
         '-p', 'baud:=9600'],
        [str(lib / 'serial_driver'), '--ros-args', '-p', f'port:={port}', '-p',
         'autostart:=active'],
        [str(lib / 'controller'), '--ros-args', '--params-file',
         os.path.join(CONFIG, 'serial_link.yaml')],
        [str(lib / 'trajectory')],
    ]
    procs = []
    try:
        for cmd in cmds:
            procs.append(Proc(cmd, env))
            assert procs[-1].ready.wait(30.0), procs[-1].output
        yield lib, env, domain_id
    finally:
        for p in reversed(procs):
            if p.p.poll() is None:
                p.stop(signal.SIGINT)


def _stamp_ns(msg) -> int:
    """A message's header stamp [ns] (rclpy's or rosbags' message alike)."""
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


def _analyse(lib, env, bag, *args) -> dict:
    """The one run of ``uwmanip-analyze BAG --json`` (a bag of one law)."""
    proc = subprocess.run([str(lib / 'uwmanip-analyze'), str(bag), '--json', *args], env=env,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    (run,) = json.loads(proc.stdout)['runs']
    return run


# [s] --wait for a stack the test expects healthy (the check returns once it is): on this
# shared 2-core host DDS has taken more than 10 s, the default, to bring a fresh
# participant a running driver's diagnostics (CI, twice), though it had its graph.
HEALTHY_WAIT = '30'
# [s] --wait where an ERROR is expected to last it out (the check waits all of it): long
# enough for that ERROR to be heard at all.
ERROR_WAIT = '15'


def _experiment(lib, env, *args) -> subprocess.Popen:
    """Start uwmanip-experiment; ``--wait HEALTHY_WAIT`` unless ``args`` give one."""
    wait = [] if '--wait' in args else ['--wait', HEALTHY_WAIT]
    return subprocess.Popen([str(lib / 'uwmanip-experiment'), *wait, *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_two_laws_on_the_serial_chain_are_recorded_completely_and_analysed(serial_stack,
                                                                           tmp_path):
    lib, env, domain = serial_stack
    out = tmp_path / 'exp'
    h = Harness(domain)
    live = {}  # /controller/error as it happened, 53 Hz, in this process: {stamp [ns]: e}
    h.node('observer').create_subscription(
        JointState, '/controller/error',
        lambda m: live.__setitem__(_stamp_ns(m), list(m.position)), QOS)
    try:
        gains = tmp_path / 'tde_smc_gains.yaml'
        gains.write_text('/**/controller:\n  ros__parameters:\n    k2: 4.5\n')
        exp = _experiment(lib, env, '--law', 'tde_nrlsmc', '--law', 'tde_smc',
                          '--gains', f'tde_smc={gains}', '--duration', '6', '--rest', '2',
                          '--out', str(out), '--progress', '2')
        deadline = time.monotonic() + 120.0
        while exp.poll() is None and time.monotonic() < deadline:
            h.spin_for(0.1)
        stdout, stderr = exp.communicate(timeout=10)
        h.spin_for(0.5)  # the last errors published before the bag closed
        # The controller's own gains are back after the experiment.
        client = AsyncParameterClient(h.node('probe'), 'controller')
        assert client.wait_for_services(timeout_sec=5.0)
        future = client.get_parameters(['k2', 'law'])
        assert h.spin_until(future.done, 5.0)
        k2, law = future.result().values
        shipped = from_yaml(os.path.join(CONFIG, 'serial_link.yaml')).config
        assert list(k2.double_array_value) == list(shipped.k2)
        assert law.string_value == 'tde_nrlsmc'
    finally:
        h.close()
    assert exp.returncode == 0, stdout + stderr
    assert stdout.count('complete') >= 4 and 'INCOMPLETE' not in stdout, stdout
    assert 't = ' in stdout  # progress
    assert '## Tracking (Tables 4 and 6)' in stdout and '| tde_smc |' in stdout
    for law in ('tde_nrlsmc', 'tde_smc'):
        assert (out / f'bag_{law}' / 'metadata.yaml').exists()
    # The bag's analysis (of the trajectory's reference, as a user runs it) is complete and
    # names the law, its gains and the link's rate.
    run = _analyse(lib, env, out / 'bag_tde_nrlsmc')
    assert run['law'] == 'tde_nrlsmc'
    assert run['parameters']['k2'] == list(from_yaml(os.path.join(CONFIG, 'serial_link.yaml'))
                                           .config.k2)
    assert _analyse(lib, env, out / 'bag_tde_smc')['parameters']['k2'] == 4.5  # --gains
    assert run['sample_rate_hz'] == pytest.approx(9600 / 10 / 18, rel=0.1)
    # Against the law's own reference the analysis sees the very errors the controller
    # published live: the same samples, stamp for stamp, and the same RMSE.  (The
    # trajectory's reference differs from the law's at the restart by the reference's
    # delivery delay, so that one is not compared sample by sample.)
    own = _analyse(lib, env, out / 'bag_tde_nrlsmc', '--reference', 'controller')
    with AnyReader([out / 'bag_tde_nrlsmc'],
                   default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        stamps = {topic: [_stamp_ns(reader.deserialize(raw, c.msgtype)) for c, _, raw in
                          reader.messages([c for c in reader.connections if c.topic == topic])]
                  for topic in ('/joint_states', '/controller/reference')}
    # The samples the law's reference covers (recorded with the sample's stamp); the
    # segment's bounds are float seconds, and the samples 18.75 ms apart.
    covered = set(stamps['/controller/reference'])
    used = [t for t in stamps['/joint_states'] if t in covered and
            own['t_start_s'] - 1e-6 <= t * 1e-9 <= own['t_end_s'] + 1e-6]
    assert len(used) == own['samples'] > 250
    assert [t for t in used if t not in live] == []
    e = np.array([live[t] for t in used])
    # To 1e-6: the live error is the reference at the sample less the measured q, whatever
    # the law predicts (lead_time) or previews (reference_lead_time).
    for j, joint in enumerate(own['joints']):
        assert joint['rmse_rad'] == pytest.approx(float(np.sqrt(np.mean(e[:, j] ** 2))),
                                                  rel=1e-6)
    # The bag holds the documented topics, QoS and every parameter set.
    with AnyReader([out / 'bag_tde_nrlsmc'],
                   default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    for topic in ('/joint_states', '/reference', '/controller/torque_applied',
                  '/controller/parameters', '/trajectory/parameters',
                  '/serial_driver/parameters', '/diagnostics'):
        assert counts.get(topic, 0) > 0, (topic, counts)


def test_ctrl_c_leaves_the_bag_readable_the_reference_holding_and_the_law_restored(
        serial_stack, tmp_path):
    lib, env, domain = serial_stack
    out = tmp_path / 'exp'
    gains = tmp_path / 'gains.yaml'
    gains.write_text('/**/controller:\n  ros__parameters:\n    k2: 4.5\n')
    exp = _experiment(lib, env, '--law', 'tde_nrlsmc', '--gains', f'tde_nrlsmc={gains}',
                      '--duration', '30', '--rest', '1', '--out', str(out), '--progress', '1')
    h = Harness(domain)
    try:
        deadline = time.monotonic() + 60.0
        while not (out / 'bag_tde_nrlsmc').exists() and time.monotonic() < deadline:
            h.spin_for(0.2)
        h.spin_for(3.0)
        exp.send_signal(signal.SIGINT)
        stdout, stderr = exp.communicate(timeout=30)
        assert exp.returncode == 130, stdout + stderr
        assert 'closed (readable)' in stderr and 'profile hold' in stderr
        client = AsyncParameterClient(h.node('probe'), 'trajectory')
        assert client.wait_for_services(timeout_sec=5.0)
        future = client.get_parameters(['profile'])
        assert h.spin_until(future.done, 5.0)
        assert future.result().values[0].string_value == 'hold'
        # The controller has its own law and gains back, as after a normal end.
        shipped = from_yaml(os.path.join(CONFIG, 'serial_link.yaml'))
        client = AsyncParameterClient(h.node('probe2'), 'controller')
        assert client.wait_for_services(timeout_sec=5.0)
        future = client.get_parameters(['law', 'k2'])
        assert h.spin_until(future.done, 5.0)
        law, k2 = future.result().values
        assert law.string_value == 'tde_nrlsmc' and 'law tde_nrlsmc again' in stderr
        assert list(k2.double_array_value) == list(shipped.values['k2'])
    finally:
        h.close()
    with AnyReader([out / 'bag_tde_nrlsmc'],
                   default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        n = sum(c.msgcount for c in reader.connections if c.topic == '/joint_states')
    assert n > 50


def test_no_stack_is_refused_with_one_line(install, domain_id, tmp_path):
    env = ros2_run_env(install, domain_id)
    lib = install / 'uwmanip' / 'lib' / 'uwmanip'
    done = subprocess.run([str(lib / 'uwmanip-experiment'), '--wait', '1', '--out',
                           str(tmp_path)], env=env, capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 2
    err = done.stderr.strip()
    assert err.count('\n') == 0 and 'no diagnostics from /controller' in err, err


def test_an_error_of_a_stack_just_started_is_waited_out_and_a_lasting_one_refused(
        install, domain_id, tmp_path):
    """The controller reports ERROR (no joint_states) until the arm streams.

    Started before the arm, the experiment waits it out within ``--wait`` and runs; with
    an arm that never comes (a driver without its device) it refuses, naming the ERROR, and
    so it does with that driver beside a healthy arm.
    """
    env = ros2_run_env(install, domain_id)
    lib = install / 'uwmanip' / 'lib' / 'uwmanip'
    procs = [Proc([str(lib / 'controller')], env),
             Proc([str(lib / 'trajectory')], env),
             Proc([str(lib / 'serial_driver'), '--ros-args', '-p',
                   'port:=/nonexistent/uwmanip_experiment'], env)]
    try:
        for p in procs:
            assert p.ready.wait(30.0), p.output
        done = subprocess.run([str(lib / 'uwmanip-experiment'), '--wait', ERROR_WAIT, '--out',
                               str(tmp_path / 'refused')], env=env, capture_output=True,
                              text=True, timeout=60)
        assert done.returncode == 2, done.stdout + done.stderr
        err = done.stderr.strip()
        assert err.count('\n') == 0 and 'reports ERROR' in err, err
        assert procs[2].stop(signal.SIGINT) == 0
        exp = _experiment(lib, env, '--law', 'tde_nrlsmc', '--duration', '1', '--rest',
                          '0.5', '--wait', '30', '--out', str(tmp_path / 'run'))
        # The experiment is up and checking (its node in the graph), the controller at ERROR.
        probe = Harness(domain_id)
        try:
            watcher = probe.node('probe')
            assert probe.spin_until(lambda: 'uwmanip_experiment' in watcher.get_node_names(),
                                    30.0), 'the experiment did not start'
        finally:
            probe.close()
        assert exp.poll() is None, exp.communicate()
        procs.append(Proc([str(lib / 'mock_hardware')], env))
        stdout, stderr = exp.communicate(timeout=90)
        # It ran: 0, or 1 when this loaded host let the 1 kHz recording fall below 99 %
        # (the README's known limitation); 2 would be the refusal.
        assert exp.returncode in (0, 1), stdout + stderr
        assert 'tde_nrlsmc: to the start point' in stdout and '## Tracking' in stdout
        assert (tmp_path / 'run' / 'bag_tde_nrlsmc').exists()
        # Every arm-side status is judged, not only the first seen: a driver without its
        # device beside the healthy mock refuses the experiment.
        procs.append(Proc([str(lib / 'serial_driver'), '--ros-args', '-p',
                           'port:=/nonexistent/uwmanip_experiment'], env))
        assert procs[-1].ready.wait(30.0), procs[-1].output
        done = subprocess.run([str(lib / 'uwmanip-experiment'), '--wait', ERROR_WAIT, '--out',
                               str(tmp_path / 'second')], env=env, capture_output=True,
                              text=True, timeout=60)
        assert done.returncode == 2, done.stdout + done.stderr
        assert 'serial_driver: servo link reports ERROR' in done.stderr, done.stderr
        # A node that publishes joint_states and reports no arm status (a second arm, or a
        # driver whose first diagnostics are still to come) is waited for, then refused.
        assert procs.pop().stop(signal.SIGINT) == 0
        # It waits all of --wait for the rogue's status (3 s was once too short on this
        # shared host for a fresh process to see even the mock's first diagnostics) and
        # refuses it then, or, when DDS discovers it only during the run (once in CI it had
        # not by the end of the check), --wait after that.  Should DDS not pair the two
        # participants for the whole 12 s run as well (not seen so far), no client could
        # know of the rogue: that attempt is repeated once with a new rogue participant,
        # and a second miss fails.
        for attempt in range(2):
            h = Harness(domain_id)
            try:
                h.node('rogue_arm').create_publisher(JointState, 'joint_states', QOS)
                done = subprocess.run([str(lib / 'uwmanip-experiment'), '--wait', '8',
                                       '--law', 'tde_nrlsmc', '--duration', '12', '--rest',
                                       '0.5', '--out', str(tmp_path / f'third{attempt}')],
                                      env=env, capture_output=True, text=True, timeout=60)
            finally:
                h.close()
            if done.returncode == 2 or attempt == 1:
                break
            assert done.returncode in (0, 1) and 'rogue' not in done.stderr, (
                done.stdout + done.stderr)
        assert done.returncode == 2, done.stdout + done.stderr
        assert '/rogue_arm publishes /joint_states but reported no arm status' in done.stderr
    finally:
        for p in reversed(procs):
            if p.p.poll() is None:
                p.stop(signal.SIGINT)


def test_a_ctrl_c_whose_exception_is_lost_still_stops_the_experiment():
    """The handler flags the signal as well as raising: the run's loop raises again at its
    next spin even if a library call swallowed the first KeyboardInterrupt."""
    from uwmanip_control.study import experiment
    experiment.raise_if_interrupted()  # nothing came: it returns
    try:
        with pytest.raises(KeyboardInterrupt):
            experiment._interrupt(signal.SIGINT, None)  # ... and say this one is lost
        with pytest.raises(KeyboardInterrupt):
            experiment.raise_if_interrupted()
    finally:
        experiment._INTERRUPTED.clear()
    experiment.raise_if_interrupted()


def test_a_publisher_discovered_during_a_run_gets_wait_seconds_then_stops_it():
    """``StackHealth.watch`` on a fake clock and a made-up graph: a joint_states publisher
    with no arm status is refused ``wait`` after it is first seen, not before; one that
    reports (or goes) in time resets the count."""
    from uwmanip_control.study.experiment_health import StackHealth, Status
    health = StackHealth('', 8.0)
    arm = {'/mock_hardware: mock arm': Status('/mock_hardware: mock arm', False, 'ok')}
    mine = ['/mock_hardware']
    assert health.watch(100.0, arm, mine) == ''
    rogue = mine + ['/rogue_arm']
    assert health.watch(101.0, arm, rogue) == ''
    assert health.watch(108.9, arm, rogue) == ''  # 7.9 s: still waiting for its status
    assert health.watch(109.0, arm, mine) == ''  # it went: forgotten
    assert health.watch(110.0, arm, rogue) == ''
    assert health.watch(117.9, arm, rogue) == ''
    assert health.watch(118.0, arm, rogue).startswith(
        '/rogue_arm publishes /joint_states but reported no arm status within 8 s')
    reported = {**arm, '/rogue_arm: mock arm': Status('/rogue_arm: mock arm', False, 'ok')}
    assert health.watch(118.1, reported, rogue) == ''  # it reported: no longer silent
    # An arm-side ERROR delivered only during the run (a driver without its device) gets
    # the same wait, then stops it.
    down = {**arm, '/serial_driver: servo link': Status('/serial_driver: servo link', True,
                                                        'link down')}
    assert health.watch(200.0, down, mine) == ''
    assert health.watch(207.9, down, mine) == ''
    assert health.watch(208.0, down, mine) == \
        '/serial_driver: servo link reports ERROR: link down'


def test_the_stack_is_refused_with_the_first_reason_that_applies():
    from uwmanip_control.study.experiment_health import StackHealth, Status

    def st(name, error=False, message='ok'):
        return {name: Status(name, error, message)}
    health = StackHealth('/uvms', 5.0)
    ctrl = st('/uvms/controller: controller')
    mock = st('/uvms/mock_hardware: mock arm')
    driver = st('/uvms/serial_driver: servo link')
    pubs = ['/uvms/mock_hardware']
    assert health.refusal({}, pubs).startswith('no diagnostics from /uvms/controller')
    assert health.refusal(ctrl, pubs).startswith('no diagnostics from the arm')
    assert health.refusal({**st('/other/controller: controller'), **mock}, pubs).startswith(
        'no diagnostics from /uvms/controller')  # another namespace's is not ours
    sick = st('/uvms/controller: controller', True, 'no joint_states')
    assert health.refusal({**sick, **mock}, pubs) == \
        '/uvms/controller: controller reports ERROR: no joint_states'
    assert not health.healthy({**sick, **mock}, pubs)
    assert health.refusal({**ctrl, **mock}, pubs + ['/uvms/extra']).startswith(
        '/uvms/extra publishes /uvms/joint_states but reported no arm status within 5 s')
    assert health.healthy({**ctrl, **mock}, pubs) and health.refusal({**ctrl, **mock}, pubs) == ''
    # With the driver and the mock firmware both up, the driver is the arm.
    both = {**ctrl, **mock, **driver}
    assert list(health.arms(both)) == ['servo link', 'mock arm']
    assert health.refusal(both, pubs + ['/uvms/serial_driver']) == ''


def test_bad_options_are_refused(install, domain_id, tmp_path):
    env = ros2_run_env(install, domain_id)
    lib = install / 'uwmanip' / 'lib' / 'uwmanip'
    for args in (['--duration', '0'], ['--law', 'pid'], ['--gains', 'tde_smc']):
        done = subprocess.run([str(lib / 'uwmanip-experiment'), *args, '--out',
                               str(tmp_path)], env=env, capture_output=True, text=True,
                              timeout=60)
        assert done.returncode == 2, (args, done.stderr)
        assert 'Traceback' not in done.stderr


def test_the_experiment_starts_from_the_sine_or_from_where_an_experiment_left_it():
    values = defaults(trajectory_params.SPECS)
    sine = dict(values, profile='sine')
    start, profile = start_point(sine)
    assert profile == 'sine'
    assert start == trajectory_params.Settings(sine).sine.sample(0.0)[0]
    left = dict(values, profile='setpoint', target=list(start))  # as an experiment ends
    assert start_point(left) == (start, 'sine')
    for other in (dict(left, target=[start[0] + 0.1, start[1]]), dict(values, profile='hold')):
        with pytest.raises(ExperimentError, match='set profile sine first'):
            start_point(other)
