"""Parameter specs: one record per parameter, the only source of its truth.  Pure.

A ``ParamSpec`` carries the type (from its default), the default, the units, the meaning,
whether it is read-only, and its range.  The ROS descriptor (``uwmanip_control.ros.
parameters``), the validation in each node's settings and the README tables are made from it.
"""

from dataclasses import dataclass
from typing import Any, Dict, Iterable, List, Optional


@dataclass(frozen=True)
class ParamSpec:
    """A declared parameter: default, meaning, units and range [low, high]."""

    name: str
    default: Any
    description: str
    units: str = ''
    low: Optional[float] = None
    high: Optional[float] = None
    read_only: bool = False
    scalar_or_array: bool = False  # a double for all joints or a per-joint double array


def names(specs: Iterable[ParamSpec]) -> List[str]:
    """Return the names of the specs, in declaration order."""
    return [s.name for s in specs]


def defaults(specs: Iterable[ParamSpec]) -> Dict[str, Any]:
    """Name -> default value, as the node declares them."""
    return {s.name: s.default for s in specs}
