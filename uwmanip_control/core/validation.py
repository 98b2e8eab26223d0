"""Parameter checks shared by the core and the nodes.

Every failure names the parameter, the offending value and the rule it breaks.
"""

import math
from typing import Any, Optional, Sequence, Tuple


class ParameterError(ValueError):
    """A parameter is out of its documented range."""

    def __init__(self, name: str, value: Any, rule: str) -> None:
        super().__init__(f'{name}={value!r} is invalid: must be {rule}')
        self.name = name
        self.value = value
        self.rule = rule


def finite(name: str, value: Any) -> float:
    """Return value as a float, or raise if it is not a finite real number."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(name, value, 'a finite real number')
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(name, value, 'a finite real number')
    return v


def in_range(name: str, value: Any, low: float, high: float,
             low_open: bool = False, high_open: bool = False) -> float:
    """Check low <= value <= high (open ends excluded) and return the float."""
    v = finite(name, value)
    too_low = v <= low if low_open else v < low
    too_high = v >= high if high_open else v > high
    if too_low or too_high:
        lb = '(' if low_open else '['
        hb = ')' if high_open else ']'
        hs = 'inf' if math.isinf(high) else f'{high:g}'
        raise ParameterError(name, value, f'in {lb}{low:g}, {hs}{hb}')
    return v


def per_joint(name: str, value: Any, n: int, low: float, high: float = math.inf,
              low_open: bool = False, high_open: bool = False) -> Tuple[float, ...]:
    """Broadcast a scalar or check a length-n sequence, each element in range."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        values: Sequence[Any] = [value] * n
    else:
        try:
            values = list(value)
        except TypeError:
            raise ParameterError(name, value, f'a number or a list of {n} numbers') from None
        if len(values) != n:
            raise ParameterError(name, value, f'a number or a list of exactly {n} numbers '
                                              f'(one per joint)')
    return tuple(in_range(f'{name}[{i}]', v, low, high, low_open, high_open)
                 for i, v in enumerate(values))


def distinct_names(name: str, value: Any, count: Optional[int] = None) -> list:
    """Return a non-empty list of distinct, non-empty names (exactly ``count`` when given)."""
    names = list(value)
    if not names or len(set(names)) != len(names) or not all(names) or \
            (count is not None and len(names) != count):
        rule = f'{count} distinct names' if count else 'a non-empty list of distinct names'
        raise ParameterError(name, value, rule)
    return names
