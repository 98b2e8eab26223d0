"""What the ``uwmanip-sim`` subcommands share: one-line refusals, params files, output.

No rclpy.  Every refusal is one line on stderr and exit code 2; a params file is loaded
exactly as the controller node would load it (``controller_params.from_yaml``).
"""

import json
import sys
from typing import Callable, Dict, Optional

from uwmanip_control.core.validation import ParameterError
from uwmanip_control.supervision.controller_params import from_yaml, Settings


def fail(prog: str, message: str) -> int:
    """Say why an input is refused, in one line on stderr; return exit code 2."""
    print(f'{prog}: {message}', file=sys.stderr)
    return 2


def load_settings(prog: str, path: str) -> Optional[Settings]:
    """Load the controller settings of a params file, or say why not and return None."""
    try:
        return from_yaml(path)
    except ParameterError as err:
        fail(prog, str(err))
        return None


def emit(result: Dict, as_json: bool, text: Callable[[Dict], str]) -> None:
    """Print ``result``: one JSON object, or ``text(result)`` and the plots it wrote."""
    if as_json:
        print(json.dumps(result))
        return
    print(text(result))
    for path in result.get('plots', []):
        print(f'wrote {path}')
