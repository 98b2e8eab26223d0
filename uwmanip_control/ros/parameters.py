"""ROS 2 side of the parameter specs: descriptors, declaration, the set callbacks."""

import math
from typing import Any, Callable, Dict, Iterable, List, Sequence

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterEvent, SetParametersResult)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from uwmanip_control.core.params import ParamSpec
from uwmanip_control.core.validation import ParameterError
from uwmanip_control.ros.qos import PARAMETERS_QOS

# Parameters every rclpy node has, accepted in a params file.
STANDARD_PARAMETERS = {'use_sim_time', 'start_type_description_service'}


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """Make the ROS ParameterDescriptor of a spec: description, units, rule, range.

    ROS ranges are closed; an open end is enforced by the node's own validation, and the
    whole rule is in ``additional_constraints``.
    """
    text = spec.description
    if spec.units:
        text += f' [{spec.units}]'
    d = ParameterDescriptor(name=spec.name, description=text, read_only=spec.read_only,
                            additional_constraints=spec.rule)
    if spec.per_joint:
        d.dynamic_typing = True
        return d
    lo, hi = spec.low, spec.high
    bounded = lo is not None and isinstance(hi, (int, float)) and math.isfinite(lo) and \
        math.isfinite(hi)
    if spec.kind == 'integer' and bounded:
        d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    elif spec.kind == 'double' and bounded:
        d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi),
                                                     step=0.0)]
    return d


def declare(node: Node, specs: Iterable[ParamSpec]) -> None:
    """Declare every spec on the node; refuse a bad or unknown override with one clear line.

    An integer literal for a double parameter (``-p k1:=3``) is taken as the double.  A value
    of the wrong type or outside the declared range raises ParameterError naming the
    parameter, the value and the rule; so does an override that names no parameter.
    """
    specs = list(specs)
    overrides = getattr(node, '_parameter_overrides', {}) or {}
    for spec in specs:
        given = overrides.get(spec.name)
        try:
            if given is not None and isinstance(spec.default, float) and \
                    isinstance(given.value, int) and not isinstance(given.value, bool):
                node.declare_parameter(spec.name, float(given.value), descriptor(spec),
                                       ignore_override=True)
            else:
                node.declare_parameter(spec.name, spec.default, descriptor(spec))
        except (InvalidParameterTypeException, InvalidParameterValueException) as err:
            shown = given.value if given is not None else spec.default
            rule = spec.rule if spec.rule == spec.kind else f'{spec.kind}, {spec.rule}'
            raise ParameterError(spec.name, shown, rule) from err
    known = {s.name for s in specs} | STANDARD_PARAMETERS
    unknown = sorted(n for n in overrides if n not in known and not n.startswith('qos_overrides.'))
    if unknown:
        raise ValueError(f'unknown parameter(s) {", ".join(unknown)} for node '
                         f'{node.get_name()}; known: {", ".join(sorted(known))}')


def value(param: Parameter) -> Any:
    """Return a parameter's value as plain Python (arrays as lists)."""
    v = param.value
    if isinstance(v, (list, tuple)) or type(v).__name__ == 'array':
        return list(v)
    return v


def current_values(node: Node, names: Iterable[str]) -> Dict[str, Any]:
    return {n: value(node.get_parameter(n)) for n in names}


def install_parameter_handlers(node: Node, names: Sequence[str],
                               check: Callable[[Dict[str, Any]], Any],
                               apply: Callable[[Any], None]) -> None:
    """Validate every change as a whole (``check`` raises ValueError), then ``apply`` it.

    A change is validated once: ``apply`` gets what ``check`` returned for it (the node's
    settings), not the values to validate again.

    Every accepted change, and the start, publish the node's complete parameter set on
    ``~/parameters`` (latched), so a bag of the run holds the values of every moment.

    ``check`` receives the node's current values with the proposed ones merged in, so a
    rule that spans two parameters sees the other's current value even when ``ros2 param
    set`` changes one at a time.  A rejection returns one SetParametersResult whose reason
    names the parameter, the value and the rule; the running core never sees it.
    """
    watched = set(names)
    checked: Dict[str, Any] = {}  # the values last accepted, and what check made of them

    def on_set(params: List[Parameter]) -> SetParametersResult:
        mine = [p for p in params if p.name in watched]
        if not mine:
            return SetParametersResult(successful=True)
        merged = current_values(node, names)
        for p in mine:
            merged[p.name] = value(p)
        try:
            result = check(merged)
        except ValueError as err:
            return SetParametersResult(successful=False, reason=str(err))
        checked['values'], checked['result'] = merged, result
        return SetParametersResult(successful=True)

    publisher = node.create_publisher(ParameterEvent, '~/parameters', PARAMETERS_QOS)

    def post_set(params: List[Parameter]) -> None:
        if any(p.name in watched for p in params):
            current = current_values(node, names)
            if checked.get('values') == current:
                result = checked['result']
            else:  # another callback refused part of the change: the node's values decide
                result = check(current)
            checked.clear()
            apply(result)
        publish_parameters(node, publisher)

    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(post_set)
    publish_parameters(node, publisher)


def publish_parameters(node: Node, publisher) -> None:
    """Publish every parameter of ``node`` with its current value, stamped with its clock."""
    names = sorted(node.list_parameters([], 0).names)
    msg = ParameterEvent(node=node.get_fully_qualified_name(),
                         new_parameters=[p.to_parameter_msg() for p in
                                         node.get_parameters(names)])
    msg.stamp = node.get_clock().now().to_msg()
    publisher.publish(msg)
