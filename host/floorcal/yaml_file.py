"""Reading a YAML file with one-line errors: shared by every module that takes YAML."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from floorcal.errors import FloorcalError, os_reason


def read_yaml(path: str | Path, error: type[FloorcalError], what: str) -> Any:
    """Parsed YAML of ``path``; on failure ``error("{path}: ...")`` naming ``what`` it is."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise error(f"{path}: cannot read {what}: {os_reason(exc)}") from None
    except UnicodeDecodeError:
        raise error(f"{path}: {what} is not UTF-8 text") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        raise error(f"{path}: YAML syntax error{where} in {what}: {problem}") from None
