"""The main job: ``uwmanip-demo``, the Section 4.3 closed loop on ROS 2 with the mock arm.

Runs ``mock_hardware`` (lockstep, simulated time, waves and model uncertainty on),
``controller`` and ``trajectory``, the node classes ``ros2 run`` starts, once per law;
records every topic into a rosbag2 (MCAP) per law, shows progress, prints the Tables 4-5
metrics beside the pure-Python study, and writes plots.

    uwmanip-demo [--law tde_nrlsmc --law tde_smc ...] [--duration 30] [--out results]

Discovery stays on loopback: it refuses to run unless ROS_AUTOMATIC_DISCOVERY_RANGE is
LOCALHOST and ROS_DOMAIN_ID is set (``.ci/demo`` sets both).
"""

import argparse
import json
import os
import shutil
import sys
import time
from typing import Dict, List, Optional, Sequence


from uwmanip_control.core import metrics
from uwmanip_control.core.sliding_mode import Law
from uwmanip_control.study import extras, sim

TOPICS = {
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/reference': 'trajectory_msgs/msg/JointTrajectory',
    '/effort_controller/commands': 'std_msgs/msg/Float64MultiArray',
    '/controller/reference': 'trajectory_msgs/msg/JointTrajectory',
    '/controller/error': 'sensor_msgs/msg/JointState',
    '/controller/sliding_surface': 'sensor_msgs/msg/JointState',
    '/controller/tde_estimate': 'sensor_msgs/msg/JointState',
    '/controller/torque_command': 'sensor_msgs/msg/JointState',
    '/controller/torque_applied': 'sensor_msgs/msg/JointState',
    '/controller/parameters': 'rcl_interfaces/msg/ParameterEvent',
    '/trajectory/parameters': 'rcl_interfaces/msg/ParameterEvent',
    '/mock_hardware/parameters': 'rcl_interfaces/msg/ParameterEvent',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/clock': 'rosgraph_msgs/msg/Clock',
}


def check_environment() -> None:
    if os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') != 'LOCALHOST' or \
            not os.environ.get('ROS_DOMAIN_ID', '').isdigit():
        raise SystemExit('uwmanip-demo: set ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and '
                         'ROS_DOMAIN_ID (bash .ci/demo does) so DDS stays on loopback')


def executable(name: str) -> str:
    """Return the console script next to this Python (a venv or a colcon install's lib/uwmanip)."""
    here = os.path.dirname(sys.executable)
    for cand in (os.path.join(here, name), shutil.which(name) or ''):
        if cand and os.access(cand, os.X_OK):
            return cand
    raise SystemExit(f'uwmanip-demo: executable {name!r} not found (install the package)')


def read_series(bag: str):
    """(t, q_ref, q, tau) from a demo bag on the law's own samples (controller/reference)."""
    from uwmanip_control.study.bag_io import read_bag
    from uwmanip_control.study.recording import align
    al = align(read_bag(bag), reference='controller')
    keep = al.covered & al.has_tau
    if not keep.any():
        raise RuntimeError(f'{bag}: no samples with joint state, reference and torque')
    return al.t[keep], al.q_ref[keep], al.q[keep], al.tau[keep]


def law_overrides(law: Law) -> Dict:
    """Return the controller parameters for the tracking case (k = 3 for the sign laws)."""
    return dict({'law': law.value}, **sim.tracking_scenario().gains[law])


class DemoLoop:
    """The three node classes and the recorder in one context: start, spin_until, stop.

    The three nodes are the classes ``ros2 run`` starts, here in one process and one
    participant with the recorder: Fast DDS delivers inside a participant without a
    transport, so the bag is complete (across processes a slow recording reader can miss
    samples at 10,000 messages/s on this 2-core machine).
    """

    def __init__(self, law: Law, bag: str) -> None:
        self.law = law
        self.bag = bag
        self.recorder = None  # study.bag_writer.BagRecorder while running
        self._nodes: List = []
        self._context = None
        self._executor = None

    @property
    def node(self):
        """Return the recorder's rclpy node once started (None before): the loop's context."""
        return self._nodes[0] if self._nodes else None

    def start(self) -> None:
        """Bring up the nodes; the arm starts once the controller holds the t = 0 point."""
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter

        from uwmanip_control.controller_node import ControllerNode
        from uwmanip_control.study.bag_writer import BagRecorder
        from uwmanip_control.trajectory_node import TrajectoryNode
        from uwmanip_driver.mock.mock_hardware_node import MockHardwareNode

        def params(values: Dict) -> List[Parameter]:
            return [Parameter(k, value=v) for k, v in values.items()]
        if os.path.exists(self.bag):
            shutil.rmtree(self.bag)
        self._context = context = rclpy.Context()
        rclpy.init(context=context)
        self._executor = executor = SingleThreadedExecutor(context=context)
        recorder_node = rclpy.create_node('uwmanip_demo_recorder', context=context)
        self._nodes.append(recorder_node)
        self.recorder = BagRecorder(recorder_node, self.bag, TOPICS, sim_time=True)
        controller = ControllerNode(context=context,
                                    parameter_overrides=params(dict(
                                        law_overrides(self.law), use_sim_time=True,
                                        # Section 4.3 as the paper runs it: the reaching
                                        # phase, and Table 3's Mbar (0.1, 0.1), whose
                                        # coupled TDE loop the check calls unstable with
                                        # the elbow straight (the run never gets there)
                                        join_from_arm=False, allow_unstable_gains=True)))
        # The profile from t = 0 as the paper's simulation has it (start_time 0: the first
        # message carries its points up to the lookahead), published ahead as on the vehicle.
        self._nodes += [TrajectoryNode(context=context, parameter_overrides=params(
            {'use_sim_time': True, 'start_time': 0.0})), controller]
        for n in self._nodes:
            executor.add_node(n)
        deadline = time.monotonic() + 10.0
        while not controller.has_reference and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        self._nodes.append(MockHardwareNode(context=context, parameter_overrides=params(
            {'mode': 'lockstep'})))
        executor.add_node(self._nodes[-1])

    def spin_until(self, duration: float, progress_every: float = 5.0) -> float:
        """Spin until ``duration`` simulated seconds are recorded; returns the wall time [s].

        Prints progress every ``progress_every`` simulated seconds; raises RuntimeError when
        simulated time stands still for 60 s of wall time.
        """
        rec, executor = self.recorder, self._executor
        t_wall = time.monotonic()
        next_report = progress_every
        last_progress = time.monotonic()
        last_sim = 0.0
        while rec.sim_time < duration:
            executor.spin_once(timeout_sec=0.05)
            if rec.sim_time >= next_report:
                wall = time.monotonic() - t_wall
                print(f'  {self.law.label:<11} t = {rec.sim_time:5.1f} / {duration:.0f} s '
                      f'simulated  ({rec.sim_time / wall:.2f}x real time)', flush=True)
                next_report += progress_every
            if rec.sim_time > last_sim:
                last_sim, last_progress = rec.sim_time, time.monotonic()
            elif time.monotonic() - last_progress > 60.0:
                raise RuntimeError('the closed loop made no progress for 60 s')
        return time.monotonic() - t_wall

    def stop(self) -> None:
        """Safe-stop and destroy every node, close the bag, shut the context down."""
        import rclpy
        for n in reversed(self._nodes):
            self._executor.remove_node(n)
            safe_stop = getattr(n, 'safe_stop', None)
            if safe_stop is not None:
                safe_stop()
        if self.recorder is not None:
            self.recorder.close()
        for n in reversed(self._nodes):
            n.destroy_node()
        self._nodes = []
        self._executor.shutdown()
        rclpy.try_shutdown(context=self._context)


def run_law(law: Law, duration: float, outdir: str, progress_every: float = 5.0) -> Dict:
    """One closed-loop run of ``duration`` simulated seconds; returns its metrics."""
    loop = DemoLoop(law, os.path.join(outdir, f'bag_{law.value}'))
    loop.start()
    try:
        wall = loop.spin_until(duration, progress_every)
    finally:
        loop.stop()
    bag = loop.bag
    t, q_ref, q, tau = read_series(bag)
    result = metrics.summarise(t, q_ref, q, tau, sim.JOINT_NAMES)
    result['wall_s'] = wall
    result['steps_per_s'] = len(t) / wall
    result['samples'] = len(t)
    result['bag'] = bag
    result['messages'] = dict(loop.recorder.counts)
    result['series'] = (t, q_ref, q, tau)
    return result


def plot(results: Dict[Law, Dict], outdir: str) -> List[str]:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    paths = []
    fig, ax = plt.subplots(3, 2, figsize=(12, 8), sharex=True)
    first = next(iter(results))
    for law, res in reversed(list(results.items())):  # the first law is drawn on top
        t, q_ref, q, tau = res['series']
        for j in range(2):
            if law is first:
                ax[0, j].plot(t, q_ref[:, j], 'k--', label='reference')
            ax[0, j].plot(t, q[:, j], label=law.label, linewidth=0.9)
            ax[1, j].plot(t, q_ref[:, j] - q[:, j], label=law.label, linewidth=0.9)
            ax[2, j].plot(t, tau[:, j], label=law.label, linewidth=0.7)
    for j in range(2):
        ax[0, j].set_title(f'joint {j + 1}')
        ax[0, j].set_ylabel('q [rad]')
        ax[1, j].set_ylabel('error [rad]')
        ax[1, j].set_ylim(-0.05, 0.35 if j == 0 else 0.12)
        ax[2, j].set_ylabel('torque [N m]')
        ax[2, j].set_xlabel('simulated time [s]')
        for a in ax[:, j]:
            a.grid(True)
            a.legend(fontsize=7)
    fig.suptitle('ROS 2 closed loop (mock arm, lockstep): Eq. 21 with waves and uncertainty')
    fig.tight_layout()
    path = os.path.join(outdir, 'closed_loop.png')
    fig.savefig(path, dpi=110)
    plt.close(fig)
    paths.append(path)
    return paths


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(prog='uwmanip-demo', description=__doc__.split('\n')[0])
    p.add_argument('--law', action='append', choices=[x.value for x in Law],
                   help='law to run (repeatable); default: tde_nrlsmc and tde_smc')
    p.add_argument('--duration', type=float, default=30.0, help='simulated seconds')
    p.add_argument('--out', default='results', help='results folder')
    args = p.parse_args(argv)
    check_environment()
    extras.require('uwmanip-demo', ['rosbags', 'matplotlib'])
    if not args.duration > 0.0:
        p.error('--duration must be > 0')
    laws = [Law(x) for x in args.law] if args.law else [Law.TDE_NRLSMC, Law.TDE_SMC]
    os.makedirs(args.out, exist_ok=True)
    print(f'uwmanip closed loop: Section 4.3 on the mock arm, {args.duration:g} s simulated, '
          f'ROS_DOMAIN_ID={os.environ["ROS_DOMAIN_ID"]} (loopback only)', flush=True)
    results = {}
    for law in laws:
        results[law] = run_law(law, args.duration, args.out)
    study, _ = sim.compare(sim.tracking_scenario(), laws, duration=args.duration)
    print(f'\n{"controller":<11} {"joint":<6} {"rise [s]":>8} {"overshoot":>10} '
          f'{"RMSE [rad]":>10} {"study RMSE":>10} {"paper RMSE":>10}')
    summary = {'scenario': 'tracking', 'duration_s': args.duration, 'controllers': {}}
    for law, res in results.items():
        for j in range(2):
            jm = res['joints'][j]
            sm = study['controllers'][law.label]['joints'][j]
            paper = sim.PAPER_TRACKING[law.label][j][2]
            print(f'{law.label:<11} {j + 1:<6} {jm["rise_time_s"]:8.3f} '
                  f'{jm["overshoot_rad"]:10.4f} {jm["rmse_rad"]:10.4f} {sm["rmse_rad"]:10.4f} '
                  f'{paper:10.4f}')
        print(f'{"":<11} steady torque pk-pk {res["torque_pk_pk_steady_nm"][0]:.3f} / '
              f'{res["torque_pk_pk_steady_nm"][1]:.3f} N m; {res["steps_per_s"]:.0f} steps/s '
              f'wall; bag {res["bag"]}')
        summary['controllers'][law.label] = {k: v for k, v in res.items() if k != 'series'}
    for path in plot(results, args.out):
        print(f'wrote {path}')
    with open(os.path.join(args.out, 'closed_loop.json'), 'w') as f:
        json.dump(summary, f, indent=2)
    print(f'wrote {os.path.join(args.out, "closed_loop.json")}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
