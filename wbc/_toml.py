"""TOML data files: reading one, and finding a shipped one by name (robot profiles, task stacks, scenarios).

Shipped files live in ``wbc/_data/<kind>`` inside the wheel and in ``<kind>/`` next to the package in a
source checkout (``robots/``, ``tasks/``), so an editable checkout and a plain ``pip install .`` behave
the same. Every error is a :class:`~wbc.errors.ConfigError` that names the file.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from .errors import ConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["data_dir", "find_data_file", "list_data_files", "read_toml", "toml_kind", "is_stack_file", "STACK_KIND",
           "tomllib"]

#: value of the top-level ``kind`` key that marks a task-stack file (``tasks/*.toml`` read by :mod:`wbc.config`;
#: the other ``tasks/*.toml`` are locomotion scenarios, :mod:`wbc.scenario`)
STACK_KIND = "ik"

_PKG = Path(__file__).resolve().parent


def data_dir(kind: str) -> Path:
    """Folder holding the shipped ``kind`` files ("robots" or "tasks")."""
    for candidate in (_PKG / "_data" / kind, _PKG.parent / kind):
        if candidate.is_dir():
            return candidate
    raise ConfigError(f"no {kind}/ data folder found next to the wbc package ({_PKG})")


def read_toml(path: str | Path) -> dict[str, Any]:
    """The parsed contents of ``path``; a missing, unreadable or malformed file raises ConfigError naming it."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read the file: {exc.strerror or exc}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p.name}: invalid TOML: {exc} (file {p})") from exc


def toml_kind(path: str | Path) -> Any:
    """The top-level ``kind`` value of a TOML file, or None if it has none or cannot be read/parsed."""
    try:
        return tomllib.loads(Path(path).read_text()).get("kind")
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None


def is_stack_file(path: str | Path) -> bool:
    """True if ``path`` is a TOML file with ``kind = "ik"`` (a task stack, not a scenario)."""
    return toml_kind(path) == STACK_KIND


def find_data_file(name_or_path: str | Path, kind: str) -> Path | None:
    """``name_or_path`` if it is an existing ``.toml`` file, else the shipped ``<kind>/<name>.toml``, else None."""
    p = Path(name_or_path)
    if p.suffix == ".toml" and p.is_file():
        return p
    try:
        q = data_dir(kind) / f"{name_or_path}.toml"
    except ConfigError:
        return None
    return q if q.is_file() else None


def list_data_files(kind: str) -> list[Path]:
    """The shipped ``<kind>/*.toml`` files, sorted by name (empty if the folder is missing)."""
    try:
        return sorted(data_dir(kind).glob("*.toml"))
    except ConfigError:
        return []
