"""Parameter specs: one record per parameter, the only source of its truth.  Pure.

A ``ParamSpec`` carries the type (from its default), the default, the units, the meaning,
whether it is read-only, and its rule: a range with open or closed ends (per joint for the
per-joint gains, where a bound may differ by joint), a fixed list length, a set of choices,
or a named check.  From it come the ROS descriptor (``uwmanip_control.ros.parameters``),
the validation of every node's settings (``validate_all``), the offline tools' loading of a
params file (``params_file``) and doc/nodes.md's tables (``markdown_table``).
"""

from dataclasses import dataclass, field
import math
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence, Tuple, Union

from uwmanip_control.core.validation import ParameterError

Bound = Union[None, float, Tuple[float, ...]]


@dataclass(frozen=True)
class Check:
    """A named rule that a range cannot say: ``fn(name, value, n_joints) -> value``."""

    rule: str  # the rule in words, for the reason, the descriptor and the docs
    fn: Callable[[str, Any, int], Any]


@dataclass(frozen=True)
class ParamSpec:
    """A declared parameter: default, meaning, units and rule.

    ``low`` / ``high``: range bounds (None: unbounded); ``high`` may be a tuple, one bound
    per joint.  ``low_open`` / ``high_open``: the bound itself is excluded.  ``per_joint``:
    a double for every joint or a list with exactly one per joint.  ``length``: a list of
    exactly this many elements.  ``choices``: the allowed strings.  ``check``: a named rule
    applied after the others.
    """

    name: str
    default: Any
    description: str
    units: str = ''
    low: Optional[float] = None
    high: Bound = None
    read_only: bool = False
    per_joint: bool = False
    low_open: bool = False
    high_open: bool = False
    length: Optional[int] = None
    choices: Tuple[str, ...] = ()
    check: Optional[Check] = field(default=None, compare=False)

    @property
    def kind(self) -> str:
        """ROS type: bool, integer, double, string, or an array of one of them."""
        if self.per_joint:
            return 'double or double[]'
        d = self.default
        if isinstance(d, bool):
            return 'bool'
        if isinstance(d, int):
            return 'integer'
        if isinstance(d, float):
            return 'double'
        if isinstance(d, str):
            return 'string'
        if isinstance(d, list):
            element = self.element_kind
            return f'{element}[]'
        raise TypeError(f'{self.name}: unsupported default {d!r}')

    @property
    def element_kind(self) -> str:
        """Element type of a list parameter (from the default, else the range)."""
        d = self.default
        if d and isinstance(d[0], str):
            return 'string'
        if d and isinstance(d[0], bool):
            return 'bool'
        if d and isinstance(d[0], int) and not isinstance(d[0], bool):
            return 'integer'
        return 'double'

    def high_for(self, i: int) -> Optional[float]:
        """Upper bound of element i (per-joint bounds: the last one beyond the list)."""
        h = self.high
        if isinstance(h, tuple):
            return h[min(i, len(h) - 1)]
        return h

    def element_range(self, i: int) -> str:
        """Return the range of element i in interval notation (its own bound per joint)."""
        if self.low is None and self.high is None:
            return ''
        hi = self.high_for(i)
        lo_s = '-inf' if self.low is None else f'{self.low:g}'
        hi_s = 'inf' if hi is None or math.isinf(hi) else f'{hi:g}'
        lb = '(' if self.low_open or self.low is None else '['
        hb = ')' if self.high_open or hi is None or math.isinf(hi) else ']'
        return f'{lb}{lo_s}, {hi_s}{hb}'

    @property
    def range_text(self) -> str:
        """The range in interval notation, '' when unbounded."""
        if self.low is None and self.high is None:
            return ''
        lo = '-inf' if self.low is None else f'{self.low:g}'
        if isinstance(self.high, tuple):
            hi = ' / '.join(f'{h:g}' for h in self.high)
        else:
            hi = 'inf' if self.high is None or math.isinf(self.high) else f'{self.high:g}'
        lb = '(' if self.low_open or self.low is None else '['
        hb = ')' if self.high_open or self.high is None or \
            (not isinstance(self.high, tuple) and math.isinf(self.high)) else ']'
        return f'{lb}{lo}, {hi}{hb}'

    @property
    def rule(self) -> str:
        """The whole rule in words (the docs' rule column and every reason)."""
        parts = []
        if self.per_joint:
            parts.append('per joint')
        elif self.length is not None:
            parts.append(f'{self.length} values')
        if self.range_text:
            parts.append(('each in ' if self.per_joint or self.length else 'in ')
                         + self.range_text)
        if self.choices:
            parts.append('one of ' + ', '.join(self.choices))
        if self.check is not None:
            parts.append(self.check.rule)
        if parts:
            return ', '.join(parts)
        return 'true or false' if self.kind == 'bool' else self.kind


def names(specs: Iterable[ParamSpec]) -> List[str]:
    """Return the names of the specs, in declaration order."""
    return [s.name for s in specs]


def defaults(specs: Iterable[ParamSpec]) -> Dict[str, Any]:
    """Return name -> default value, as the node declares them."""
    return {s.name: s.default for s in specs}


def _number(spec: ParamSpec, label: str, v: Any, i: int, whole: Any) -> float:
    bound = spec.element_range(i)
    rule = f'a finite number in {bound}' if bound else 'a finite number'
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ParameterError(label, whole, rule)
    x = float(v)
    lo, hi = spec.low, spec.high_for(i)
    if lo is not None and (x < lo or (spec.low_open and x == lo)):
        raise ParameterError(label, v, f'in {bound}')
    if hi is not None and (x > hi or (spec.high_open and x == hi)):
        raise ParameterError(label, v, f'in {bound}')
    return x


def _as_list(spec: ParamSpec, value: Any) -> list:
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        try:
            return list(value)
        except TypeError:
            raise ParameterError(spec.name, value, f'a list, {spec.rule}') from None
    return list(value)


def validate(spec: ParamSpec, value: Any, n_joints: int) -> Any:
    """Check ``value`` against the spec; return it in canonical form, else ParameterError.

    Canonical forms: bool, int, float, str, a list of float / int / str, and for per-joint
    parameters a tuple of ``n_joints`` floats (a single number is broadcast).
    """
    name = spec.name
    kind = spec.kind
    if spec.per_joint:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            items = [value] * n_joints
        else:
            items = _as_list(spec, value)
            if len(items) != n_joints:
                raise ParameterError(name, value, f'a number or exactly {n_joints} numbers '
                                                  f'(one per joint), {spec.rule}')
        out: Any = tuple(_number(spec, f'{name}[{i}]', v, i, v) for i, v in enumerate(items))
    elif kind == 'bool':
        if not isinstance(value, bool):
            raise ParameterError(name, value, 'true or false')
        out = value
    elif kind == 'integer':
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParameterError(name, value, f'an integer, {spec.rule}')
        _number(spec, name, value, 0, value)
        out = int(value)
    elif kind == 'double':
        out = _number(spec, name, value, 0, value)
    elif kind == 'string':
        if not isinstance(value, str):
            raise ParameterError(name, value, f'a string, {spec.rule}')
        if spec.choices and value not in spec.choices:
            raise ParameterError(name, value, spec.rule)
        out = value
    else:  # a list
        items = _as_list(spec, value)
        if spec.length is not None and len(items) != spec.length:
            raise ParameterError(name, value, spec.rule)
        element = spec.element_kind
        if element == 'string':
            if not all(isinstance(x, str) for x in items):
                raise ParameterError(name, value, f'a list of strings, {spec.rule}')
            out = list(items)
        elif element == 'integer':
            if not all(isinstance(x, int) and not isinstance(x, bool) for x in items):
                raise ParameterError(name, value, f'a list of integers, {spec.rule}')
            out = [int(_number(spec, f'{name}[{i}]', x, i, x)) for i, x in enumerate(items)]
        else:
            out = [_number(spec, f'{name}[{i}]', x, i, x) for i, x in enumerate(items)]
    if spec.check is not None:
        out = spec.check.fn(name, out, n_joints)
    return out


def validate_all(specs: Sequence[ParamSpec], values: Dict[str, Any],
                 n_joints: Optional[int] = None) -> Dict[str, Any]:
    """Validate every spec's value (``joints`` first: its length is the joint count).

    Values missing from ``values`` take the spec's default.  Returns name -> canonical value.
    """
    by_name = {s.name: s for s in specs}
    out: Dict[str, Any] = {}
    if 'joints' in by_name:
        out['joints'] = validate(by_name['joints'], values.get('joints',
                                                               by_name['joints'].default), 0)
        n_joints = len(out['joints'])
    n = n_joints if n_joints is not None else 2
    for spec in specs:
        if spec.name not in out:
            out[spec.name] = validate(spec, values.get(spec.name, spec.default), n)
    return out


def unknown_keys(specs: Iterable[ParamSpec], keys: Iterable[str],
                 standard: Iterable[str] = ()) -> List[str]:
    """Keys that name no spec (nor a standard parameter every node has), sorted."""
    known = set(names(specs)) | set(standard)
    return sorted(k for k in keys if k not in known and not k.startswith('qos_overrides.'))


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return f'{value:g}'
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_fmt(v) for v in value) + ']'
    return str(value)


def markdown_table(specs: Iterable[ParamSpec]) -> str:
    """Make a node's parameter table for doc/nodes.md from the specs."""
    rows = ['| parameter | type | default | units | rule | runtime | meaning |',
            '|---|---|---|---|---|---|---|']
    for s in specs:
        rows.append(f'| `{s.name}` | {s.kind} | `{_fmt(s.default)}` | {s.units or "-"} | '
                    f'{s.rule} | {"read-only" if s.read_only else "yes"} | '
                    f'{s.description} |')
    return '\n'.join(rows)


# ---------------------------------------------------------------------- named checks
def _distinct_names(count: Optional[int]) -> Check:
    def fn(name: str, value: list, n: int) -> list:
        if not value or len(set(value)) != len(value) or not all(value) or \
                (count is not None and len(value) != count):
            raise ParameterError(name, value, rule)
        return value
    rule = f'{count} distinct names' if count else 'a non-empty list of distinct names'
    return Check(rule, fn)


def _signs(name: str, value, n: int):
    items = value if isinstance(value, list) else [value]
    if not items or any(isinstance(x, bool) or x not in (1, -1) for x in items):
        raise ParameterError(name, value, '+1 or -1 each')
    return value


SIGNS = Check('+1 or -1 each', _signs)


def _limit_pairs(name: str, value, n: int):
    if len(value) != 2 * n or any(not value[2 * i] < value[2 * i + 1] for i in range(n)):
        raise ParameterError(name, value, f'{2 * n} numbers [lower1, upper1, ...] with '
                             'lower < upper')
    return value


LIMIT_PAIRS = Check('2 numbers per joint [lower1, upper1, ...], lower < upper', _limit_pairs)
DISTINCT_NAMES = _distinct_names(None)
TWO_DISTINCT_NAMES = _distinct_names(2)
