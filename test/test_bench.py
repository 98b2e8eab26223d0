"""uwmanip-bench's ROS suite against the real controller process: replies, and its own latency."""

import math

from uwmanip_control.study import ros_bench
from uwmanip_control.study.demo import executable


def test_the_controller_round_trip_bench_gets_every_reply(domain_id, monkeypatch):
    """Samples stamped by the wall clock: the controller answers each and reports its latency.

    (Stamps that ran 1 ms a sample ahead of the clock were refused after a second of them
    as future stamps, and the bench stopped with "no reply within 2 s".  A sample that a
    stall of this loaded host delays past the controller's max_sample_age gets no command:
    the bench sends it again, freshly stamped, and counts it.)
    """
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    out = ros_bench.measure_round_trips([executable('controller')] + ros_bench.CONTROLLER_ARGS,
                                        n=3000)
    assert out['resent'] < 30  # a stall now and then, not a refused stream
    assert math.isfinite(out['median_us']) and 0.0 < out['median_us'] <= out['p99_us']
    assert out['round_trips_per_s'] > 50.0
    # the controller's own receipt-to-publish figures, from its diagnostics
    assert 0.0 < out['internal_median_us'] <= out['internal_p99_us_worst_window']
