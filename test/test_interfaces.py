"""The ROS graph each node makes, in each of its modes, is what core/interfaces.py declares.

doc/nodes.md is generated from those declarations, so an interface added, removed,
renamed, retyped or given another QoS in a node fails here until it is declared (and then
test_reference_docs fails until the page is regenerated).
"""

from typing import Dict, Set, Tuple

import pytest

from ros_harness import Harness
from uwmanip_control.controller_node import ControllerNode
from uwmanip_control.core import interfaces
from uwmanip_control.core.interfaces import Kind, Qos
from uwmanip_control.trajectory_node import TrajectoryNode
from uwmanip_driver.mock.mock_hardware_node import MockHardwareNode
from uwmanip_driver.serial_driver_node import SerialDriverNode

# rclpy's own on every node: parameter services, type description, rosout, parameter events.
STANDARD = {'/rosout', '/parameter_events'}
STANDARD_SERVICES = ('describe_parameters', 'get_parameter_types', 'get_parameters',
                     'list_parameters', 'set_parameters', 'set_parameters_atomically',
                     'get_type_description')
RELIABILITY = {1: 'reliable', 2: 'best effort'}
DURABILITY = {1: 'transient local', 2: 'volatile'}

CASES = {  # id: (node class, parameters, modes)
    'controller': (ControllerNode, {}, ()),
    'trajectory': (TrajectoryNode, {}, ('twist jog',)),
    'trajectory-start-from-reference': (TrajectoryNode, {'start_from': 'reference',
                                                         'start_wait': 30.0},
                                        ('start_from reference', 'twist jog')),
    'trajectory-stamped-jog': (TrajectoryNode, {'jog_tool_stamped': True}, ('stamped jog',)),
    'mock_hardware-realtime': (MockHardwareNode, {}, ('topic',)),
    'mock_hardware-lockstep': (MockHardwareNode, {'mode': 'lockstep'}, ('topic', 'lockstep')),
    'mock_hardware-serial': (MockHardwareNode, {'serial_port': 'PTY'}, ('serial',)),
    'serial_driver': (SerialDriverNode, {'port': 'PTY', 'autostart': 'unconfigured'}, ()),
}


def _resolve(node: str, name: str) -> str:
    return f'/{node}/{name[2:]}' if name.startswith('~/') else \
        name if name.startswith('/') else f'/{name}'


def _graph(observer, names: Tuple[str, ...]) -> Dict[Kind, Set[Tuple[str, str]]]:
    out: Dict[Kind, Set[Tuple[str, str]]] = {k: set() for k in Kind}
    for name in names:
        for kind, query in ((Kind.PUBLISHES, observer.get_publisher_names_and_types_by_node),
                            (Kind.SUBSCRIBES, observer.get_subscriber_names_and_types_by_node),
                            (Kind.SERVICE, observer.get_service_names_and_types_by_node)):
            try:
                found = query(name, '/')
            except Exception:  # noqa: B902 (rclpy raises NodeNameNonExistentError)
                continue
            for topic, types in found:
                if topic in STANDARD or (kind is Kind.SERVICE and
                                         topic.split('/')[-1] in STANDARD_SERVICES):
                    continue
                out[kind].update((topic, t) for t in types)
    return out


@pytest.mark.parametrize('case', sorted(CASES))
def test_the_graph_of_a_node_is_its_declaration(domain_id, tmp_path, case):
    cls, params, modes = CASES[case]
    params = {k: str(tmp_path / 'pty') if v == 'PTY' else v for k, v in params.items()}
    h = Harness(domain_id)
    try:
        node = h.add(cls, params)
        name = node.get_name()
        declared = interfaces.of(name, modes)
        want = {k: {(_resolve(name, i.name), i.type) for i in declared if i.kind is k}
                for k in Kind}
        observer = h.node('observer')
        names = (name, f'{name}_io')  # the hot path's helper node takes the hot topics
        h.spin_until(lambda: _graph(observer, names) == want, 10.0)
        assert _graph(observer, names) == want
        for i in declared:
            if i.kind is Kind.SERVICE:
                continue
            topic = _resolve(name, i.name)
            infos = (observer.get_publishers_info_by_topic(topic) if i.kind is Kind.PUBLISHES
                     else observer.get_subscriptions_info_by_topic(topic))
            mine = [x.qos_profile for x in infos if x.node_name in names]
            seen = {(RELIABILITY.get(int(q.reliability)), DURABILITY.get(int(q.durability)))
                    for q in mine}
            if i.qos in (Qos.DEMAND, Qos.LATCHED_AND_STREAM):
                assert seen == {('reliable', 'transient local'), ('reliable', 'volatile')}, i
            elif i.qos is Qos.SYSTEM:
                assert seen == {('reliable', 'volatile')}, i
            else:
                assert seen == {i.qos.value[:2]}, (i, seen)
    finally:
        h.close()


def test_every_mode_a_declaration_names_is_known_and_tested():
    for node, items in interfaces.NODES.items():
        known = {m for m, _ in interfaces.MODES.get(node, ())}
        assert {i.when for i in items if i.when} <= known, node
        tested = {m for cls, _, modes in CASES.values() for m in modes}
        assert known <= tested, node
