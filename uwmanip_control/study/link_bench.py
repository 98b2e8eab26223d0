"""What the RS232 link costs: ``uwmanip-bench --suite link``.

* rate: the achieved STATE rate of ``serial_driver`` against the wire limit of an 18-byte
  frame at 9600 bps (53.3 Hz), with ``mock_hardware`` in serial mode on a paced pty;
* latency: the driver's time from the last byte of a frame read to JointState published;
* CPU: the driver process's CPU share at full link rate (from /proc);
* tracking against the rate: the Section 4.2 / 4.3 simulations at 1 kHz, over the 9600 bps
  link and over a 115200 bps link, with the Table 3 gains and with config/serial_link.yaml.
All processes stay on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, ROS_DOMAIN_ID).
"""

import os
import tempfile
import time
from typing import Dict

from uwmanip_control.core.params_file import config_path
from uwmanip_driver.link import protocol as p


def _cpu_seconds(pid: int) -> float:
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def measure_driver(seconds: float = 10.0) -> Dict:
    from uwmanip_control.study import ros_bench
    from uwmanip_control.study.demo import executable
    path = os.path.join(tempfile.mkdtemp(prefix='uwmanip_link_'), 'uwarm')
    share = config_path('serial_link.yaml')
    procs = [ros_bench.spawn([executable('mock_hardware'), '--ros-args', '-p',
                              f'serial_port:={path}', '-p', 'baud:=9600'])]
    client = ros_bench.BenchClient()
    try:
        deadline = time.monotonic() + 10.0
        while not os.path.exists(path) and time.monotonic() < deadline:
            time.sleep(0.05)
        procs.append(ros_bench.spawn([executable('serial_driver'), '--ros-args', '-p',
                                      f'port:={path}', '-p', 'autostart:=active']))
        procs.append(ros_bench.spawn([executable('controller'), '--ros-args',
                                      '--params-file', share]))
        procs.append(ros_bench.spawn([executable('trajectory')]))
        if not client.spin_until(lambda: (client.diag_value(
                'servo link', 'state_frames') or 0) > 50, 30.0):
            raise RuntimeError('the serial link did not come up')
        driver = procs[1].pid
        frames0 = client.diag_value('servo link', 'state_frames')
        cpu0, t0 = _cpu_seconds(driver), time.monotonic()
        lat = []
        end = t0 + seconds
        last = None
        while time.monotonic() < end:
            client.spin_until(lambda: False, 0.2)
            _, values = client.diagnostics.values('servo link')
            stamp = values.get('latency_p99_ms')
            if stamp is not None and stamp != last:
                last = stamp
                lat.append((float(values['latency_median_ms']), float(stamp)))
        span = time.monotonic() - t0
        frames = client.diag_value('servo link', 'state_frames') - frames0
        p99_all = client.diag_value('servo link', 'latency_p99_ms_recent')
        cpu = (_cpu_seconds(driver) - cpu0) / span
        wire = 1.0 / p.frame_time(p.FrameType.STATE, 9600)
        maxima = sorted(x[1] for x in lat)  # per 1 s window (~52 frames): its p99 = its max
        return {'state_rate_hz': frames / span, 'wire_limit_hz': wire,
                'rate_share_of_wire': frames / span / wire,
                'latency_median_ms': sorted(x[0] for x in lat)[len(lat) // 2],
                'latency_window_max_ms_median': maxima[len(maxima) // 2],
                'latency_window_max_ms_worst': maxima[-1],
                'latency_p99_ms': p99_all,
                'driver_cpu_share_of_one_core': cpu}
    finally:
        ros_bench.stop(procs)
        client.close()


def tracking_against_rate() -> Dict:
    from uwmanip_control.supervision.controller_params import from_yaml
    from uwmanip_control.core.sliding_mode import ControllerConfig, Law
    from uwmanip_control.study import sim
    link_cfg = from_yaml(config_path('serial_link.yaml')).config
    cases = {'1 kHz': {}, '115200 bps': sim.Link.from_baud(115200).timing(),
             '9600 bps': sim.Link.from_baud(9600).timing()}
    gains = {'table3': ControllerConfig(), 'serial_link': link_cfg}
    out = {}
    for rate, timing in cases.items():
        for gname, cfg in gains.items():
            row = {}
            for scn in (sim.tracking_scenario(), sim.setpoint_scenario()):
                try:
                    run = sim.simulate(scn, Law.TDE_NRLSMC, config=cfg, **timing)
                except FloatingPointError:
                    row[scn.name] = 'diverged'
                    continue
                m = sim.result_metrics(run)
                row[scn.name] = {'rmse_rad': [j['rmse_rad'] for j in m['joints']],
                                 'rmse_steady_rad': m['rmse_steady_rad'],
                                 'torque_pk_pk_steady_nm': m['torque_pk_pk_steady_nm']}
            out[f'{rate} / {gname}'] = row
    return out


def run() -> Dict:
    return {'driver': measure_driver(), 'tracking': tracking_against_rate()}
