"""ROS 2 side of the parameter specs: descriptors, declaration, the set callbacks."""

from dataclasses import dataclass
import math
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.node import Node
from rclpy.parameter import Parameter

# Parameters every rclpy node has, accepted in a params file.
STANDARD_PARAMETERS = {'use_sim_time', 'start_type_description_service'}


@dataclass(frozen=True)
class ParamSpec:
    """A declared parameter: default, meaning, units and range (for the descriptor)."""

    name: str
    default: Any
    description: str
    units: str = ''
    low: Optional[float] = None
    high: Optional[float] = None
    read_only: bool = False
    scalar_or_array: bool = False  # a double for all joints or a per-joint double array

    def descriptor(self) -> ParameterDescriptor:
        text = self.description
        if self.units:
            text += f' [{self.units}]'
        d = ParameterDescriptor(name=self.name, description=text, read_only=self.read_only)
        if self.scalar_or_array:
            d.dynamic_typing = True
            d.additional_constraints = 'a double for every joint, or a list with one per joint'
        elif isinstance(self.default, bool):
            pass
        elif isinstance(self.default, int) and self.low is not None:
            d.integer_range = [IntegerRange(from_value=int(self.low), to_value=int(self.high),
                                            step=1)]
        elif isinstance(self.default, float) and self.low is not None and \
                math.isfinite(self.low) and self.high is not None and math.isfinite(self.high):
            d.floating_point_range = [FloatingPointRange(from_value=float(self.low),
                                                         to_value=float(self.high), step=0.0)]
        return d


def declare(node: Node, specs: Iterable[ParamSpec]) -> None:
    """Declare every spec on the node, then refuse overrides that name no parameter."""
    specs = list(specs)
    for spec in specs:
        node.declare_parameter(spec.name, spec.default, spec.descriptor())
    known = {s.name for s in specs} | STANDARD_PARAMETERS
    overrides = getattr(node, '_parameter_overrides', {}) or {}
    unknown = sorted(n for n in overrides if n not in known and not n.startswith('qos_overrides.'))
    if unknown:
        raise ValueError(f'unknown parameter(s) {", ".join(unknown)} for node '
                         f'{node.get_name()}; known: {", ".join(sorted(known))}')


def value(param: Parameter) -> Any:
    """A parameter's value as plain Python (arrays as lists)."""
    v = param.value
    if isinstance(v, (list, tuple)) or type(v).__name__ == 'array':
        return list(v)
    return v


def current_values(node: Node, names: Iterable[str]) -> Dict[str, Any]:
    return {n: value(node.get_parameter(n)) for n in names}


def install_parameter_handlers(node: Node, names: Sequence[str],
                               check: Callable[[Dict[str, Any]], Any],
                               apply: Callable[[Dict[str, Any]], None]) -> None:
    """Validate every change as a whole (``check`` raises ValueError), then ``apply`` it.

    ``check`` receives the node's current values with the proposed ones merged in, so a
    rule that spans two parameters sees the other's current value even when ``ros2 param
    set`` changes one at a time.  A rejection returns one SetParametersResult whose reason
    names the parameter, the value and the rule; the running core never sees it.
    """
    watched = set(names)

    def on_set(params: List[Parameter]) -> SetParametersResult:
        mine = [p for p in params if p.name in watched]
        if not mine:
            return SetParametersResult(successful=True)
        merged = current_values(node, names)
        for p in mine:
            merged[p.name] = value(p)
        try:
            check(merged)
        except ValueError as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def post_set(params: List[Parameter]) -> None:
        if any(p.name in watched for p in params):
            apply(current_values(node, names))

    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(post_set)
