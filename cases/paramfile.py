"""Reading a solver's parameter file: the one way both solvers resolve their ``params`` argument."""

from __future__ import annotations

import copy
import json
from pathlib import Path


def read_params(params, default_path: Path, error: type[Exception] = ValueError) -> tuple[dict, str]:
    """The parameter document that ``params`` names, and where it came from.

    None: the solver's shipped file ``default_path``; a path: that JSON file; a dict: a copy of it.
    Returns (document, source: the file's path or ``"dict"``); checking its content is the solver's.
    A missing file, invalid JSON or another type raises ``error`` naming the value."""
    if params is None:
        params = default_path
    if isinstance(params, (str, Path)):
        path = Path(params)
        if not path.is_file():
            raise error(f"params = {str(path)!r}: no such file")
        try:
            return json.loads(path.read_text()), str(path)
        except json.JSONDecodeError as exc:
            raise error(f"params = {str(path)!r}: not valid JSON ({exc})") from None
        except UnicodeDecodeError as exc:
            raise error(f"params = {str(path)!r}: not UTF-8 text (byte {exc.start}: a binary file?); expected a "
                        f"JSON parameter file") from None
    if isinstance(params, dict):
        return copy.deepcopy(params), "dict"
    raise error(f"params = {params!r}: allowed None, a path to a JSON file, or a dict")
