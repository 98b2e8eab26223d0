"""``uwmanip-experiment``: the four-law comparison on the running system, one bag per law.

Against whatever stack is running in this domain (the mock in real time, the serial chain
with the mock firmware on a pty, or the real arm), started with ``ros2 run``:

1. checks the stack: diagnostics from the controller and from the arm (``mock arm`` or
   ``servo link``) within ``--wait``, an arm status from every node that publishes
   ``joint_states``, none at ERROR by then, and the parameter services of the controller
   and the trajectory; it refuses to start otherwise (exit code 2);
2. per law: brings the reference to the profile's start point with a quintic move and rests
   there (``--rest``), switches ``law`` (and the gains of ``--gains LAW=FILE``) through the
   parameter services, starts a bag, restarts the profile at t = 0 (``trajectory
   ~/restart``), runs it for ``--duration`` and closes the bag;
3. reports the share of the stamped streams it recorded (``/joint_states``,
   ``/controller/torque_applied``) against what their publishers say they published (their
   diagnostics counters, recorded in the bag), and calls a run complete only at >= 99 %;
4. ends at the start point with the controller's law and gains as they were (the
   trajectory at profile setpoint there, from which the next experiment starts as from the
   sine), and prints the ``uwmanip-analyze`` tables of the bags.

Ctrl-C stops at once: the bag is closed (readable), the reference holds where it stands
(profile ``hold``), so the arm holds.  ``--demo`` runs today's in-process path instead (the
1 kHz mock in lockstep, recorded in the same process).

Exit codes: 0 all runs complete; 1 a run incomplete (its bag and report still written);
2 bad options or no healthy stack; 130 interrupted.
"""

import argparse
import math
import os
import shutil
import signal
import sys
import time
from typing import Any, Dict, List, Optional, Sequence, Tuple

from uwmanip_control.core import hardware
from uwmanip_control.core.sliding_mode import Law
from uwmanip_control.study import extras
from uwmanip_control.study.experiment_health import ARM_STATUS, StackHealth, Status

COMPLETE_SHARE = 0.99  # a run is complete when this share of each stamped stream is recorded
STAMPED = ('joint_states', 'controller/torque_applied')
MOVE_S = 3.0  # [s] at most, the quintic move to the start point within the rest


def topics(ns: str) -> Dict[str, str]:
    """Return the recorded topics under namespace ``ns`` ({name: type})."""
    from uwmanip_control.study.demo import TOPICS
    prefix = '/' + ns.strip('/') if ns.strip('/') else ''
    out = {}
    for name, kind in TOPICS.items():
        if name in ('/clock', '/diagnostics'):
            out[name] = kind
        else:
            out[prefix + name] = kind
    out[prefix + '/serial_driver/parameters'] = 'rcl_interfaces/msg/ParameterEvent'
    return out


class ExperimentError(RuntimeError):
    """The stack is missing, unhealthy, or refused a step; the message says which."""


class Experiment:
    """The client side: parameters, the trajectory restart, bags, health."""

    def __init__(self, ns: str = '', wait: float = 10.0) -> None:
        from rclpy.parameter_client import AsyncParameterClient
        from std_srvs.srv import Trigger

        from uwmanip_control.ros.session import DiagnosticsReader, Session
        self.ns = '/' + ns.strip('/') if ns.strip('/') else ''
        self.session = Session()
        self.node = self.session.node('uwmanip_experiment')
        self.diag = DiagnosticsReader(self.node)
        self.controller = AsyncParameterClient(self.node, f'{self.ns}/controller')
        self.trajectory = AsyncParameterClient(self.node, f'{self.ns}/trajectory')
        self.restart_client = self.node.create_client(Trigger, f'{self.ns}/trajectory/restart')
        self._trigger = Trigger
        self.wait = wait
        self.health = StackHealth(self.ns, wait)

    # ------------------------------------------------------------------ health
    def statuses(self) -> Dict[str, Status]:
        """Return the last diagnostics status of every name seen, as the health rules read it."""
        from diagnostic_msgs.msg import DiagnosticStatus
        return {name: Status(st.name, st.level == DiagnosticStatus.ERROR, st.message)
                for name, st in self.diag.last.items()}

    def publishers(self) -> List[str]:
        """Return the nodes publishing joint_states ('/ns/name')."""
        return [f'{info.node_namespace.rstrip("/")}/{info.node_name}' for info in
                self.node.get_publishers_info_by_topic(f'{self.ns}/joint_states')]

    def watch(self, now: float) -> None:
        """Stop the run (ExperimentError) on what ``StackHealth.watch`` says, at ``now`` [s]."""
        why = self.health.watch(now, self.statuses(), self.publishers())
        if why:
            raise ExperimentError(why)

    def check(self) -> str:
        """Wait for a healthy stack; the arm's status name, or ExperimentError.

        A stack just started reports ERROR for a moment (the controller has no joint_states
        until the arm streams), so an ERROR refuses only if it lasts the whole ``wait``.
        Once healthy it listens one diagnostics period more, so that every arm-side status
        is judged (the mock firmware's and the driver's, in serial mode, come up to a period
        apart), and names the driver as the arm when both run.
        """
        health = self.health
        s = self.session
        if s.spin_until(lambda: health.healthy(self.statuses(), self.publishers()),
                        self.wait):
            s.spin_for(1.5 * hardware.DIAGNOSTICS_PERIOD_S)
        why = health.refusal(self.statuses(), self.publishers())
        if why:
            raise ExperimentError(why)
        for client, name in ((self.controller, 'controller'), (self.trajectory, 'trajectory')):
            if not client.wait_for_services(timeout_sec=self.wait):
                raise ExperimentError(f'no parameter services of {self.ns}/{name}')
        if not self.restart_client.wait_for_service(timeout_sec=self.wait):
            raise ExperimentError(f'no {self.ns}/trajectory/restart service')
        return next(iter(health.arms(self.statuses())))

    # ------------------------------------------------------------------ parameters
    def get(self, client, names: Sequence[str]) -> Dict[str, Any]:
        from rclpy.parameter import parameter_value_to_python
        future = client.get_parameters(list(names))
        if not self.session.spin_until(future.done, 5.0):
            raise ExperimentError('a parameter read timed out')
        values = future.result().values
        return {n: parameter_value_to_python(v) for n, v in zip(names, values)}

    def set_values(self, client, values: Dict[str, Any], what: str) -> None:
        from rclpy.parameter import Parameter
        future = client.set_parameters([Parameter(k, value=v) for k, v in values.items()])
        if not self.session.spin_until(future.done, 5.0):
            raise ExperimentError(f'setting {what} timed out')
        for (name, _), r in zip(values.items(), future.result().results):
            if not r.successful:
                raise ExperimentError(f'{what} refused {name}: {r.reason}')

    def restart(self) -> None:
        future = self.restart_client.call_async(self._trigger.Request())
        if not self.session.spin_until(future.done, 5.0) or not future.result().success:
            raise ExperimentError('the trajectory refused ~/restart')

    def close(self) -> None:
        self.session.close()


def start_point(values: Dict[str, Any]) -> Tuple[List[float], str]:
    """Return the sine profile's point at t = 0 [rad] and the profile the experiment runs.

    The trajectory runs the sine, or holds its start point (profile setpoint, target the
    sine's point at t = 0 to 1e-9 rad): where an experiment leaves it, so the next one
    runs without a change by hand.  Any other profile or target is refused.
    """
    from uwmanip_control.supervision.trajectory_params import Settings
    s = Settings(values)
    start = s.sine.sample(0.0)[0]
    if s.kind.value == 'sine':
        return start, 'sine'
    if s.kind.value == 'setpoint' and all(
            abs(a - b) <= 1e-9 for a, b in zip(s.setpoint.target, start)):
        return start, 'sine'
    raise ExperimentError(f"the trajectory's profile is {s.kind.value!r}"
                          + (" away from the sine's start point" if s.kind.value == 'setpoint'
                             else '') + ': the experiment runs the sine profile (Eq. 21 by '
                          'default); set profile sine first')


def recorded_share(bag: str, ns: str) -> Dict[str, Tuple[int, int]]:
    """{topic: (recorded, published)} of the stamped streams in ``bag``.

    Published counts come from the publishers' diagnostics recorded in the same bag
    (``joint_states_published`` of the arm, ``commands`` of the controller, one
    torque_applied each), read at the stamp of the newest message counted
    (``<counter>_last_stamp_ns``), or, from a publisher without it, at the diagnostics'
    stamp; a stream without them is judged by its stamp gaps instead.
    """
    from pathlib import Path

    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores

    from uwmanip_control.study.recording import counted_share, expected_count
    prefix = '/' + ns.strip('/') if ns.strip('/') else ''
    wanted = {f'{prefix}/{t}' for t in STAMPED}
    sources = {f'{prefix}/joint_states': (tuple(f': {a}' for a in ARM_STATUS),
                                          'joint_states_published'),
               f'{prefix}/controller/torque_applied': ((': controller',), 'commands')}
    stamps: Dict[str, List[float]] = {t: [] for t in wanted}
    # topic -> status name -> readings (stamp, count): one publisher's counter per status
    counters: Dict[str, Dict[str, List[Tuple[float, float]]]] = {t: {} for t in wanted}
    undated = set()  # statuses whose counter comes without its newest message's stamp
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic in wanted or c.topic == '/diagnostics']
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            if conn.topic != '/diagnostics':
                stamps[conn.topic].append(t)
                continue
            for st in msg.status:
                for topic, (suffixes, key) in sources.items():
                    if st.name.startswith(f'{prefix}/') and st.name.endswith(suffixes):
                        kv = {x.key: x.value for x in st.values}
                        if key not in kv:
                            continue
                        last = kv.get(f'{key}_last_stamp_ns', '')
                        if not last.isdigit():
                            undated.add(st.name)
                        counters[topic].setdefault(st.name, []).append(
                            (int(last) * 1e-9 if last.isdigit() else t, float(kv[key])))
    out = {}
    for topic, v in stamps.items():
        if not v:
            continue
        shares = [counted_share(v, readings, newest=name not in undated)
                  for name, readings in counters[topic].items()]
        shares = [x for x in shares if x is not None and x[1] > 0]
        # The publisher of the stream is the one whose counter moved most.
        out[topic] = max(shares, key=lambda x: x[1]) if shares else (len(v), expected_count(v))
    return out


def run_live(args) -> int:
    from uwmanip_control.core.params_file import node_values
    from uwmanip_control.study.bag_writer import BagRecorder
    from uwmanip_control.supervision import controller_params, trajectory_params
    gains = {}
    for item in args.gains or []:
        law, _, path = item.partition('=')
        if law not in [x.value for x in Law] or not path:
            print(f'uwmanip-experiment: --gains {item!r}: use LAW=FILE with LAW one of '
                  f'{", ".join(x.value for x in Law)}', file=sys.stderr)
            return 2
        try:
            gains[law] = node_values(path, 'controller')
        except (OSError, ValueError) as err:
            print(f'uwmanip-experiment: --gains {path}: {err}', file=sys.stderr)
            return 2
    exp = Experiment(args.namespace, args.wait)
    recorder: Optional[BagRecorder] = None
    bags: List[str] = []
    incomplete: List[str] = []
    original: Dict[str, Any] = {}
    try:
        arm = exp.check()
        traj_values = exp.get(exp.trajectory, trajectory_params.NAMES)
        start, profile = start_point(traj_values)
        original = exp.get(exp.controller, controller_params.NAMES)
        to_start = {'profile': 'setpoint', 'target': start,
                    'move_duration': min(MOVE_S, args.rest)}
        print(f'uwmanip experiment: {", ".join(args.law)} against {exp.ns or "/"} ({arm}), '
              f'{args.duration:g} s each, rest {args.rest:g} s; start point '
              f'{[round(x, 4) for x in start]} rad', flush=True)
        for law in args.law:
            print(f'{law}: to the start point, rest {args.rest:g} s', flush=True)
            exp.set_values(exp.trajectory, to_start, 'trajectory')
            exp.session.spin_for(args.rest)
            raise_if_interrupted()
            exp.set_values(exp.controller, dict(gains.get(law, {}), law=law), 'controller')
            bag = os.path.join(args.out, f'bag_{law}')
            if os.path.exists(bag):
                shutil.rmtree(bag)
            recorder = BagRecorder(exp.node, bag, topics(args.namespace), args.storage)
            exp.session.spin_for(0.5)  # subscriptions matched, latched values in
            exp.set_values(exp.trajectory, {'profile': profile}, 'trajectory')
            exp.restart()
            t0 = time.monotonic()
            next_report = args.progress
            while time.monotonic() - t0 < args.duration:
                exp.session.spin_for(min(0.1, args.duration - (time.monotonic() - t0)))
                raise_if_interrupted()
                exp.watch(time.monotonic())
                if time.monotonic() - t0 >= next_report:
                    n = recorder.counts.get(f'{exp.ns}/joint_states', 0)
                    print(f'  {law:<11} t = {time.monotonic() - t0:5.1f} / '
                          f'{args.duration:g} s, {n} joint states recorded', flush=True)
                    next_report += args.progress
            recorder.close()
            recorder = None
            bags.append(bag)
            for topic, (got, want) in recorded_share(bag, args.namespace).items():
                share = min(got / want, 1.0) if want else 1.0
                verdict = 'complete' if share >= COMPLETE_SHARE else 'INCOMPLETE'
                print(f'  {law:<11} {topic}: recorded {got} of {want} ({100 * share:.1f} %) '
                      f'{verdict}', flush=True)
                if share < COMPLETE_SHARE:
                    incomplete.append(f'{law} {topic}')
        exp.set_values(exp.trajectory, to_start, 'trajectory')
        exp.set_values(exp.controller, _restore(original, gains), 'controller')
        print(f'done: the arm holds the start point; controller law {original["law"]} again',
              flush=True)
    except ExperimentError as err:
        print(f'uwmanip-experiment: {err}', file=sys.stderr)
        if original:  # a run had begun: stop it as Ctrl-C does
            _stop(exp, recorder, 'stopped', _restore(original, gains))
            recorder = None
        return 2
    except KeyboardInterrupt:
        _stop(exp, recorder, 'interrupted', _restore(original, gains) if original else {})
        recorder = None
        return 130
    finally:
        if recorder is not None:
            recorder.close()
        exp.close()
    return _report(args, bags, incomplete)


def _restore(original: Dict[str, Any], gains: Dict[str, Dict[str, Any]]) -> Dict[str, Any]:
    """Return the controller values the experiment changes, as they were before it."""
    return {k: original[k] for k in ('law',) + tuple(_gain_keys(gains))}


def _stop(exp: Experiment, recorder, why: str, restore: Dict[str, Any]) -> None:
    """Stop a run: the bag closed (readable), the reference holding, the law restored.

    The controller gets back the law and gains it had (``restore``), as the end does.
    """
    if recorder is not None:
        recorder.close()
        print(f'{why}: {recorder.path} closed (readable)', file=sys.stderr)
    try:
        exp.set_values(exp.trajectory, {'profile': 'hold'}, 'trajectory')
        print(f'{why}: the reference holds where it stood (trajectory profile hold)',
              file=sys.stderr)
    except ExperimentError as err:
        print(f'{why}: could not set profile hold: {err}', file=sys.stderr)
    if restore:
        try:
            exp.set_values(exp.controller, restore, 'controller')
            print(f'{why}: controller law {restore["law"]} again', file=sys.stderr)
        except ExperimentError as err:
            print(f'{why}: could not restore the controller: {err}', file=sys.stderr)


def _gain_keys(gains: Dict[str, Dict[str, Any]]) -> List[str]:
    keys = set()
    for values in gains.values():
        keys |= set(values)
    return sorted(keys - {'law'})


def _report(args, bags: List[str], incomplete: List[str]) -> int:
    from uwmanip_control.study.analyze import analyse_bags, markdown
    from uwmanip_control.study.bag_io import BagError
    try:
        runs = analyse_bags(bags, ns=args.namespace)
    except BagError as err:
        print(f'uwmanip-experiment: {err}', file=sys.stderr)
        return 2
    print()
    print(markdown(runs), end='')
    if incomplete:
        print(f'\nINCOMPLETE (< {100 * COMPLETE_SHARE:g} % recorded): {", ".join(incomplete)}; '
              'at 1 kHz record in the same process (--demo) or with ros2 bag record')
        return 1
    return 0


def run_demo(args) -> int:
    from uwmanip_control.study import demo
    demo.check_environment()
    bags = []
    for law in args.law:
        res = demo.run_law(Law(law), args.duration, args.out)
        bags.append(res['bag'])
    return _report(args, bags, [])


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(prog='uwmanip-experiment', description=__doc__.split('\n')[0])
    p.add_argument('--law', action='append', choices=[x.value for x in Law],
                   help='law to run (repeatable); default: all four')
    p.add_argument('--duration', type=float, default=30.0, help='seconds per law')
    p.add_argument('--rest', type=float, default=5.0, help='seconds at the start point')
    p.add_argument('--gains', action='append', metavar='LAW=FILE',
                   help="a params file of the controller's gains for one law (repeatable)")
    p.add_argument('--out', default='experiment', help='folder of the bags')
    p.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    p.add_argument('--namespace', default='', help='the stack namespace, e.g. /arm1')
    p.add_argument('--wait', type=float, default=10.0, help='seconds to wait for the stack')
    p.add_argument('--progress', type=float, default=5.0, help='seconds between progress lines')
    p.add_argument('--demo', action='store_true',
                   help='run the 1 kHz mock in this process (lockstep) instead of a stack')
    args = p.parse_args(argv)
    for name in ('duration', 'rest', 'wait', 'progress'):
        v = getattr(args, name)
        if not (math.isfinite(v) and v > 0.0):
            p.error(f'--{name} must be a finite number > 0')
    args.law = args.law or [x.value for x in Law]
    extras.require('uwmanip-experiment', ['rosbags'])
    os.makedirs(args.out, exist_ok=True)
    # SIGTERM stops like Ctrl-C: the bag is closed and the arm left holding.  Both set a
    # flag as well as raising, so a KeyboardInterrupt some library call swallows still stops
    # the run within a spin (once in CI, a Ctrl-C was lost and the experiment ran on).
    _INTERRUPTED.clear()
    signal.signal(signal.SIGTERM, _interrupt)
    signal.signal(signal.SIGINT, _interrupt)
    return run_demo(args) if args.demo else run_live(args)


_INTERRUPTED: List[int] = []  # the signals received, for raise_if_interrupted


def _interrupt(signum, frame) -> None:
    _INTERRUPTED.append(signum)
    raise KeyboardInterrupt


def raise_if_interrupted() -> None:
    """Raise KeyboardInterrupt when SIGINT or SIGTERM came, even if its own was lost."""
    if _INTERRUPTED:
        raise KeyboardInterrupt


if __name__ == '__main__':
    sys.exit(main())
