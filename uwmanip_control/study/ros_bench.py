"""ROS 2 benchmarks across processes, each beside a bare rclpy ping-pong of the same run.

* ping-pong floor: JointState out, Float64MultiArray back, through a process that does no
  work (the lowest any rclpy design can reach on this machine);
* controller latency: JointState out, effort command back, through the real ``controller``;
* lockstep throughput: ``mock_hardware`` (lockstep) <-> ``controller``, steps per second;
* real time: ``mock_hardware`` at 1 kHz with ``controller``, share of periods late by more
  than 0.5 ms.

Run: ``uwmanip-bench --suite ros`` (sets nothing itself: ROS_AUTOMATIC_DISCOVERY_RANGE and
ROS_DOMAIN_ID must be set, as ``.ci/env`` does).
"""

import os
import statistics
import sys
import time
from typing import Dict, List, Optional

from uwmanip_control.core import hardware
from uwmanip_control.core.metrics import percentile

ROUND_TRIPS = 6000
# [s] a sample unanswered this long is sent again, freshly stamped: longer than the
# controller's default max_sample_age (0.1 s), past which a stalled host's sample gets no
# command.
RESEND_S = 0.25
NO_REPLY_S = 2.0  # [s] no reply to a sample and its resends for this long: the bench fails


# The bench paces its samples by the round trip, not as a plant would: the discrete-time
# check would judge the 1 kHz gains at that period and refuse them, which is not what the
# bench measures (the transport's latency).
CONTROLLER_ARGS = ['--ros-args', '-p', 'allow_unstable_gains:=true']


def _percentiles(xs: List[float]) -> Dict[str, float]:
    return {'median_us': statistics.median(xs) * 1e6, 'p99_us': percentile(xs, 99.0) * 1e6}


def echo_main() -> int:
    """Run the bare echo process: reply to every JointState with a Float64MultiArray."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from uwmanip_control.ros.qos import QOS
    rclpy.init()
    node = rclpy.create_node('bench_echo')
    pub = node.create_publisher(Float64MultiArray, 'effort_controller/commands', QOS)
    node.create_subscription(JointState, 'joint_states',
                             lambda m: pub.publish(Float64MultiArray(data=[0.0, 0.0])), QOS)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


class BenchClient:
    """In-process side: sends JointStates, times the replies, reads diagnostics."""

    def __init__(self) -> None:
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

        from uwmanip_control.ros.qos import QOS, REFERENCE_QOS
        from uwmanip_control.ros.servo_modes import announce_ready_arm
        from uwmanip_control.ros.session import DiagnosticsReader, Session
        self.session = Session()
        self.node = self.session.node('uwmanip_bench')
        self.executor = self.session.executor
        self.JointState = JointState
        self.pub = self.node.create_publisher(JointState, 'joint_states', QOS)
        self.ref_pub = self.node.create_publisher(JointTrajectory, 'reference', REFERENCE_QOS)
        # The bench is the arm's side: it says no stop is latched and torque acts.
        self._arm = announce_ready_arm(self.node, hardware.JOINT_NAMES, 'uwmanip-bench')
        self._ref = JointTrajectory(joint_names=list(hardware.JOINT_NAMES), points=[
            JointTrajectoryPoint(positions=[0.3, 0.1], velocities=[0.0, 0.0],
                                 accelerations=[0.0, 0.0])])
        self.replies = 0
        self.node.create_subscription(Float64MultiArray, 'effort_controller/commands',
                                      self._on_reply, QOS)
        self.diagnostics = DiagnosticsReader(self.node)

    def _on_reply(self, msg) -> None:
        self.replies += 1

    def spin_until(self, pred, timeout: float) -> bool:
        return self.session.spin_until(pred, timeout, step=0.005)

    def diag_value(self, suffix: str, key: str) -> Optional[float]:
        """One numeric diagnostics value of the status ending with ``suffix``, or None."""
        return self.diagnostics.value(suffix, key)

    def wait_for_peer(self, timeout: float = 20.0) -> None:
        ok = self.spin_until(lambda: self.pub.get_subscription_count() > 0 and
                             self.node.count_publishers('effort_controller/commands') > 0,
                             timeout)
        if not ok:
            raise RuntimeError('benchmark peer did not appear')

    def round_trips(self, n: int) -> Dict[str, float]:
        """Time ``n`` JointState -> command round trips (after 100 of warm-up).

        Each sample is stamped with the wall clock (ROS time without /clock), strictly
        later than the one before, as a driver stamps its samples: the controller refuses a
        stamp more than ``hardware.MAX_CLOCK_SKEW_S`` ahead of its clock, and gives no
        command for one that reached it older than its ``max_sample_age`` (a host stall).
        A sample without a reply after ``RESEND_S`` is sent again, freshly stamped (counted
        in ``resent``; its round trip counts from the first send).
        """
        self.ref_pub.publish(self._ref)
        msg = self.JointState(name=list(hardware.JOINT_NAMES), position=[0.0, 0.0],
                              velocity=[0.0, 0.0], effort=[0.0, 0.0])
        rtts = []
        t_start = time.perf_counter()
        t = 0.0
        resent = 0

        def send() -> None:
            nonlocal t
            t = max(time.time(), t + 1e-6)
            msg.header.stamp.sec = int(t)
            msg.header.stamp.nanosec = int((t - int(t)) * 1e9)
            self.pub.publish(msg)
        for k in range(n + 100):
            before = self.replies
            t0 = t_sent = time.perf_counter()
            send()
            while self.replies == before:
                self.executor.spin_once(timeout_sec=RESEND_S / 5.0)
                now = time.perf_counter()
                if now - t0 > NO_REPLY_S:
                    raise RuntimeError(f'no reply within {NO_REPLY_S:g} s')
                if now - t_sent > RESEND_S:
                    t_sent = now
                    resent += 1
                    send()
            if k >= 100:  # warm-up
                rtts.append(time.perf_counter() - t0)
            else:
                t_start = time.perf_counter()
        out = _percentiles(rtts)
        out['round_trips_per_s'] = n / (time.perf_counter() - t_start)
        out['resent'] = resent
        return out

    def close(self) -> None:
        self.session.close()


def spawn(args: List[str]):
    from uwmanip_control.ros import session
    return session.spawn(args)


def stop(procs) -> None:
    from uwmanip_control.ros import session
    session.stop(procs)


def _exe(name: str) -> str:
    from uwmanip_control.study.demo import executable
    return executable(name)


def measure_round_trips(peer: List[str], n: int = ROUND_TRIPS) -> Dict[str, float]:
    """Measure ``n`` round trips through ``peer``.

    For the controller also its own receipt-to-publish latency (its diagnostics, windows of
    1 s).
    """
    client = BenchClient()
    procs = [spawn(peer)]
    windows: List[Dict[str, str]] = []

    def on_diag(msg) -> None:
        for st in msg.status:
            vals = {kv.key: kv.value for kv in st.values}
            if st.name.endswith('controller') and 'latency_p99_ms' in vals:
                windows.append(vals)
    from diagnostic_msgs.msg import DiagnosticArray

    from uwmanip_control.ros.qos import QOS
    client.node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, QOS)
    try:
        client.wait_for_peer()
        out = client.round_trips(n)
        if 'controller' in os.path.basename(peer[0]):
            client.spin_until(lambda: len(windows) >= 2, 3.0)
            busy = [w for w in windows if float(w['loop_rate_hz']) > 100.0]
            if busy:
                out['internal_median_us'] = 1e3 * statistics.median(
                    float(w['latency_median_ms']) for w in busy)
                out['internal_p99_us_worst_window'] = 1e3 * max(
                    float(w['latency_p99_ms']) for w in busy)
        return out
    finally:
        stop(procs)
        client.close()


def measure_pair(mock_args: List[str], seconds: float) -> Dict[str, float]:
    """Run mock + controller for ``seconds`` of wall time; read the mock's diagnostics."""
    client = BenchClient()
    procs = [spawn([_exe('mock_hardware'), '--ros-args'] + mock_args),
             spawn([_exe('controller')] + CONTROLLER_ARGS)]
    try:
        if not client.spin_until(lambda: (client.diag_value('mock arm', 'steps') or 0) > 0,
                                 30.0):
            raise RuntimeError('mock_hardware did not start stepping')
        steps0 = client.diag_value('mock arm', 'steps')
        late0 = client.diag_value('mock arm', 'late_periods')
        t0 = time.monotonic()
        client.spin_until(lambda: False, seconds)
        # Wait for a fresh diagnostics message after the window.
        mark = client.diag_value('mock arm', 'steps')
        client.spin_until(lambda: client.diag_value('mock arm', 'steps') != mark, 3.0)
        span = time.monotonic() - t0
        steps = client.diag_value('mock arm', 'steps') - steps0
        late = client.diag_value('mock arm', 'late_periods') - late0
        return {'steps_per_s': steps / span, 'steps': steps, 'late_share': late / max(steps, 1)}
    finally:
        stop(procs)
        client.close()


def run() -> Dict:
    floor = measure_round_trips([sys.executable, '-m', 'uwmanip_control.study.ros_bench', 'echo'])
    ctrl = measure_round_trips([_exe('controller')] + CONTROLLER_ARGS)
    lockstep = measure_pair(['-p', 'mode:=lockstep'], 10.0)
    realtime = measure_pair(['-p', 'mode:=realtime'], 10.0)
    return {
        'pingpong_floor': floor,
        'controller_round_trip': ctrl,
        'controller_receipt_to_publish_us': {
            'median': ctrl.get('internal_median_us'),
            'p99_worst_window': ctrl.get('internal_p99_us_worst_window')},
        'controller_round_trip_ratio_to_floor': ctrl['median_us'] / floor['median_us'],
        'controller_rate_ratio_to_floor': ctrl['round_trips_per_s'] /
        floor['round_trips_per_s'],
        'lockstep_steps_per_s': lockstep['steps_per_s'],
        'lockstep_ratio_to_floor': lockstep['steps_per_s'] / floor['round_trips_per_s'],
        'realtime_1khz_late_share': realtime['late_share'],
        'realtime_steps_per_s': realtime['steps_per_s'],
    }


if __name__ == '__main__':
    if sys.argv[1:] == ['echo']:
        sys.exit(echo_main())
    import json
    print(json.dumps(run(), indent=2))
