"""The colcon-installed executables, started as separate processes as `ros2 run` would."""

import glob
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from sensor_msgs.msg import JointState

from ros_harness import Harness, ros2_run_env
from uwmanip_control.ros.qos import QOS

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), '..'))
EXECUTABLES = ('mock_hardware', 'controller', 'trajectory', 'serial_driver', 'uwmanip-sim')


def test_install_layout(install):
    lib = install / 'uwmanip' / 'lib' / 'uwmanip'
    for name in EXECUTABLES:
        assert os.access(lib / name, os.X_OK), name
    share = install / 'uwmanip' / 'share'
    assert (share / 'ament_index' / 'resource_index' / 'packages' / 'uwmanip').exists()
    configs = sorted(os.path.basename(p) for p in glob.glob(str(share / 'uwmanip' / 'config' /
                                                                '*.yaml')))
    assert configs == ['controller.yaml', 'mock_hardware.yaml', 'serial_driver.yaml',
                       'serial_link.yaml', 'serial_link_sway.yaml', 'trajectory.yaml']
    assert (share / 'uwmanip' / 'package.xml').exists()
    launch_dir = share / 'uwmanip' / 'launch'
    launch = sorted(os.path.basename(p) for p in glob.glob(str(launch_dir / '*.launch.py')))
    assert launch == ['arm.launch.py', 'chain.launch.py', 'control.launch.py', 'mock.launch.py']


def test_the_installed_executables_run_the_installed_modules(install, domain_id):
    """What `ros2 run` starts imports the copies colcon installed, not this source tree."""
    lib = install / 'uwmanip' / 'lib' / 'uwmanip'
    env = ros2_run_env(install, domain_id)
    with open(lib / 'controller') as f:
        python = f.readline()[2:].strip()  # the entry point's own interpreter
    code = ('import uwmanip_control.controller_node as c, uwmanip_driver.serial_driver_node '
            'as d; print(c.__file__); print(d.__file__)')
    done = subprocess.run([python, '-c', code], env=env, capture_output=True, text=True,
                          timeout=60, cwd=str(install))
    assert done.returncode == 0, done.stderr
    for path in done.stdout.split():
        assert path.startswith(str(install)) and not path.startswith(REPO + os.sep), path


def test_executables_close_the_loop_with_no_arguments(install, domain_id):
    lib = install / 'uwmanip' / 'lib' / 'uwmanip'
    env = ros2_run_env(install, domain_id)
    procs = [subprocess.Popen([str(lib / name)], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
             for name in ('mock_hardware', 'controller', 'trajectory')]
    h = Harness(domain_id)
    try:
        errors = []
        sub = h.node('observer')
        sub.create_subscription(JointState, '/controller/error',
                                lambda m: errors.append((time.monotonic(), list(m.position))),
                                QOS)
        assert h.spin_until(lambda: len(errors) > 100, 30.0), 'the loop did not close'
        t_first = errors[0][0]
        h.spin_until(lambda: errors[-1][0] - t_first > 5.0, 20.0)
        late = np.array([e for t, e in errors if t - t_first > 3.0])
        rmse = np.sqrt(np.mean(late ** 2, axis=0))
        # Real time, three Python processes and this observer at 1 kHz on a shared 2-core
        # machine: after the 1 s reaching phase the paper's scenario tracks to 0.004 rad on
        # a quiet machine and to 0.02-0.31 rad when the machine is loaded (late 1 kHz ticks
        # delay the commands; README, known limitations).  Accuracy is held by the lockstep
        # tests; this one holds that the executables close a stable loop: an unstable one
        # saturates and runs off by radians.
        assert np.all(rmse < 0.5), rmse
        assert np.max(np.abs(late)) < 1.5, np.max(np.abs(late), axis=0)
    finally:
        h.close()
        for p in procs:
            p.send_signal(signal.SIGINT)
        outputs = []
        for p in procs:
            try:
                out, _ = p.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                out, _ = p.communicate()
            outputs.append(out)
    for p, out in zip(procs, outputs):
        assert p.returncode == 0, out


def test_invalid_parameters_exit_with_a_clear_error(install, domain_id):
    lib = install / 'uwmanip' / 'lib' / 'uwmanip'
    env = ros2_run_env(install, domain_id)
    done = subprocess.run([str(lib / 'controller'), '--ros-args', '-p', 'delta:=1.5'],
                          env=env, capture_output=True, text=True, timeout=30)
    assert done.returncode == 2
    assert 'delta[0]=1.5 is invalid' in done.stderr and '(0, 1)' in done.stderr
    assert 'Traceback' not in done.stderr and len(done.stderr.strip().splitlines()) == 1


def test_pip_install_gives_the_packages_and_the_scripts(pip_site, tmp_path):
    target = pip_site
    for name in ('uwmanip-sim', 'controller', 'mock_hardware', 'serial_driver'):
        assert (target / 'bin' / name).exists(), name
    env = dict(os.environ, PYTHONPATH=str(target))
    out = subprocess.run([sys.executable, '-m', 'uwmanip_control.study.sim', 'compare',
                          '--scenario', 'setpoint', '--duration', '0.2', '--json', '--jobs',
                          '1'], capture_output=True, text=True, env=env, timeout=120,
                         cwd=str(tmp_path))
    assert out.returncode == 0, out.stderr
    assert '"scenario": "setpoint"' in out.stdout


BAD_START = [
    ('trajectory', ['rate_hz:=0.0'], 'rate_hz'),
    ('controller', ['delay_samples:=0'], 'delay_samples'),
    ('controller', ['law:=1'], 'law'),
    ('controller', ['law:=pid'], 'law'),
    ('controller', ['torque_limits:=[28.0]'], 'torque_limits'),
    ('controller', ['torque_limits:=1e9'], 'torque_limits'),
    ('mock_hardware', ['wave_bands:=0'], 'wave_bands'),
    ('serial_driver', ['torque_limits:=[28.0, 30.0]'], 'torque_limits'),
    ('serial_driver', ['directions:=[1, 2]'], 'directions'),
    ('serial_driver', ['velocity_limits:=[7.0, 6.0]'], 'velocity_limits'),
    ('controller', ['position_limits:=[1.0, 0.0, -2.0, 2.0]'], 'position_limits'),
    ('trajectory', ['target:=[2.0, 0.0]'], 'target'),
    ('mock_hardware', ['estop_action:=stop'], 'estop_action'),
]


@pytest.mark.parametrize('exe,args,name', BAD_START)
def test_a_bad_value_at_start_up_is_one_line_and_exit_code_2(install, domain_id, exe,
                                                             args, name):
    lib = install / 'uwmanip' / 'lib' / 'uwmanip'
    cmd = [str(lib / exe), '--ros-args'] + [x for a in args for x in ('-p', a)]
    done = subprocess.run(cmd, env=ros2_run_env(install, domain_id), capture_output=True,
                          text=True, timeout=30)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and 'Traceback' not in done.stderr, done.stderr
    assert lines[0].startswith('[FATAL] invalid parameters:') and name in lines[0], lines


def test_integer_literals_for_double_parameters_are_taken(install, domain_id):
    lib = install / 'uwmanip' / 'lib' / 'uwmanip'
    p = subprocess.Popen([str(lib / 'controller'), '--ros-args', '-p', 'feedback_timeout:=1',
                          '-p', 'k1:=3'], env=ros2_run_env(install, domain_id),
                         stderr=subprocess.PIPE, text=True)
    try:
        first = p.stderr.readline()
        assert 'feedback_timeout 1.0 s' in first, first
    finally:
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=10)
    assert p.returncode == 0, err


def test_shipped_configs_are_found_from_the_install(install, domain_id, tmp_path):
    env = ros2_run_env(install, domain_id)
    out = subprocess.run([sys.executable, '-c', 'from uwmanip_control.core.params_file import '
                          'config_path; print(config_path("serial_link.yaml"))'], env=env,
                         capture_output=True, text=True, cwd=str(tmp_path), timeout=30)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().startswith(str(install / 'uwmanip' / 'share' / 'uwmanip'))
