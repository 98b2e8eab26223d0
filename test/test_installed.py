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

from ros_harness import Harness
from uwmanip_control.ros.qos import QOS

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), '..'))
EXECUTABLES = ('mock_hardware', 'controller', 'trajectory', 'serial_driver', 'uwmanip-sim')


@pytest.fixture(scope='module')
def install(tmp_path_factory):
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


def ros2_run_env(install, domain_id):
    """What sourcing install/setup.bash gives `ros2 run`: the package on the paths."""
    env = dict(os.environ)
    site = glob.glob(str(install / 'uwmanip' / 'lib' / 'python3*' / 'site-packages'))
    assert site, 'no site-packages in the install'
    env['PYTHONPATH'] = os.pathsep.join(site + [env.get('PYTHONPATH', '')])
    env['AMENT_PREFIX_PATH'] = os.pathsep.join([str(install / 'uwmanip'),
                                                env.get('AMENT_PREFIX_PATH', '')])
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    return env


def test_install_layout(install):
    lib = install / 'uwmanip' / 'lib' / 'uwmanip'
    for name in EXECUTABLES:
        assert os.access(lib / name, os.X_OK), name
    share = install / 'uwmanip' / 'share'
    assert (share / 'ament_index' / 'resource_index' / 'packages' / 'uwmanip').exists()
    configs = sorted(os.path.basename(p) for p in glob.glob(str(share / 'uwmanip' / 'config' /
                                                                '*.yaml')))
    assert configs == ['controller.yaml', 'mock_hardware.yaml', 'serial_driver.yaml',
                       'serial_link.yaml', 'trajectory.yaml']
    assert (share / 'uwmanip' / 'package.xml').exists()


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
        # Real time on a shared 2-core machine: after the 1 s reaching phase the paper's
        # scenario tracks to well under 0.02 rad.
        assert np.all(rmse < 0.02), rmse
        assert len(errors) / (errors[-1][0] - t_first) > 200.0  # the loop runs fast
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
    assert 'delta[0]=1.5 is invalid: must be in (0, 1)' in done.stderr


def test_pip_install_gives_the_packages_and_the_scripts(tmp_path):
    target = tmp_path / 'site'
    done = subprocess.run([sys.executable, '-m', 'pip', 'install', '--no-deps',
                           '--no-build-isolation', '--target', str(target), REPO],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    for name in ('uwmanip-sim', 'controller', 'mock_hardware', 'serial_driver'):
        assert (target / 'bin' / name).exists(), name
    env = dict(os.environ, PYTHONPATH=str(target))
    out = subprocess.run([sys.executable, '-m', 'uwmanip_control.study.sim', 'compare',
                          '--scenario', 'setpoint', '--duration', '0.2', '--json', '--jobs',
                          '1'], capture_output=True, text=True, env=env, timeout=120,
                         cwd=str(tmp_path))
    assert out.returncode == 0, out.stderr
    assert '"scenario": "setpoint"' in out.stdout
