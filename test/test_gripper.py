"""The gripper's move on a fake clock: moving, arrived, stalled (pure)."""

import math

from uwmanip_control.core.gripper import GripperMove, GripperWatch


def watch() -> GripperWatch:
    return GripperWatch(tolerance=0.02, stall_time=1.5)


def test_a_move_is_moving_until_a_report_is_within_tolerance_then_arrived():
    g = watch()
    assert g.state is GripperMove.NONE
    g.report(0.0, 0.0)
    g.command(1.5, 0.0)
    assert g.state is GripperMove.MOVING
    assert not g.report(0.9, 1.0)  # at the STATUS rate, getting there
    assert g.report(1.49, 2.0) and g.state is GripperMove.ARRIVED
    assert 'arrived at 1.500 rad' in g.text()
    assert not g.report(1.3, 3.0) and g.state is GripperMove.ARRIVED  # latched


def test_a_gripper_that_stops_short_is_stalled_after_stall_time():
    g = watch()
    g.report(0.0, 0.0)
    g.command(1.5, 0.0)
    g.report(0.8, 1.0)
    g.report(0.81, 2.0)  # the jaws met an object at about 0.8 rad
    assert g.state is GripperMove.MOVING
    assert g.tick(2.6) and g.state is GripperMove.STALLED  # 1.6 s without 0.02 rad
    assert 'stalled at 0.810 rad short of 1.500 rad' in g.text()
    g.command(0.0, 3.0)  # open again: a new move
    assert g.state is GripperMove.MOVING
    assert g.report(0.0, 4.0) and g.state is GripperMove.ARRIVED


def test_a_move_already_there_has_arrived_at_once_and_nan_is_no_report():
    g = watch()
    g.report(0.5, 0.0)
    g.command(0.51, 0.0)
    assert g.state is GripperMove.ARRIVED
    g.command(1.0, 1.0)
    assert not g.report(math.nan, 1.5) and g.position == 0.5


def test_a_move_with_no_report_yet_is_moving_until_it_stalls():
    g = watch()
    g.command(1.0, 0.0)  # no STATUS yet: the position is unknown
    assert not g.tick(10.0) and g.state is GripperMove.MOVING
    assert 'at unknown' in g.text()
    g.report(0.0, 10.0)
    assert g.tick(11.6) and g.state is GripperMove.STALLED


def test_the_mock_gripper_travels_at_its_speed_and_an_object_stops_it_closing():
    from uwmanip_driver.mock.gripper_plant import GripperPlant, SPEED
    g = GripperPlant(object_at=0.5)
    g.target = 1.5
    g.step(0.1)
    assert g.position == 0.0  # disabled: no torque, no travel
    g.enabled = True
    for _ in range(100):
        g.step(0.001)
    assert math.isclose(g.position, 0.1 * SPEED)
    for _ in range(2000):
        g.step(0.001)
    assert g.position == 0.5  # the jaws met the object
    g.target = 0.0
    for _ in range(1000):
        g.step(0.001)
    assert g.position == 0.0  # opening is free
