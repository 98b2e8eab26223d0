"""The serial driver's autostart policy (supervision/driver_lifecycle.py), on a fake clock."""

from uwmanip_driver.link.serial_transport import Backoff
from uwmanip_driver.supervision.driver_lifecycle import Lifecycle, StartPolicy, Transition

U, I, A = Lifecycle.UNCONFIGURED, Lifecycle.INACTIVE, Lifecycle.ACTIVE


def test_unconfigured_waits_for_a_manager():
    policy = StartPolicy('unconfigured', Backoff(0.1, 1.0))
    assert [policy.step(U, t) for t in (0.0, 1.0, 10.0)] == [None] * 3


def test_configure_is_retried_at_the_backoff_until_the_board_answers():
    policy = StartPolicy('inactive', Backoff(0.125, 0.5))  # binary fractions: exact sums
    tries = [k / 64 for k in range(128) if policy.step(U, k / 64) is Transition.CONFIGURE]
    assert tries == [0.0, 0.125, 0.375, 0.875, 1.375, 1.875]  # doubling to the cap, 0.5 s
    assert policy.step(I, 2.0) is None and policy.done
    assert policy.step(U, 3.0) is None  # cleaned up by the operator: not configured again


def test_activate_is_tried_once_whatever_it_answers():
    policy = StartPolicy('active', Backoff(0.1, 1.0))
    assert policy.step(U, 0.0) is Transition.CONFIGURE
    assert policy.step(I, 0.05) is Transition.ACTIVATE
    assert policy.step(I, 0.1) is None  # refused (outside the limits): a person looks
    assert policy.step(U, 5.0) is None


def test_a_node_driven_by_someone_else_ends_the_policy():
    policy = StartPolicy('active', Backoff(0.1, 1.0))
    assert policy.step(A, 0.0) is None and policy.done  # activated by a manager first
    policy = StartPolicy('inactive', Backoff(0.1, 1.0))
    assert policy.step(Lifecycle.FINALIZED, 0.0) is None and policy.done
