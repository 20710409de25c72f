"""Contact forces keyed as the plant and the profile name the contacts (``out.forces["FL_FOOT"]``).

A contact built without a name is named after its frame with a prefix (``"contact:FL_FOOT"`` for a
:class:`~wbc.tasks.contact.PointContact`, ``"contact6d:left_sole_link"`` for a
:class:`~wbc.tasks.contact.Contact6D`); the plant (:meth:`~wbc.plants.MujocoPlant.contact_forces`)
and the profile (``[feet] frames``) say ``"FL_FOOT"``. :class:`ContactForces` keys each force by
the frame for such contacts (a contact the user named keeps its name) and still accepts the
prefixed names, as aliases, for one release. A key that is neither raises
:class:`UnknownContactError`, which names the keys that exist.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from .errors import InputError

__all__ = ["ContactForces", "ForceKeys", "UnknownContactError", "PREFIXES", "force_keys", "frame_key"]

#: the prefixes of the default contact names (wbc/tasks/contact.py), kept as aliases
PREFIXES = ("contact:", "contact6d:")


def frame_key(name: str) -> str:
    """The key of the contact named ``name``: the frame of a default name, else the name."""
    for p in PREFIXES:
        if name.startswith(p):
            return name[len(p):]
    return name


class UnknownContactError(InputError, KeyError):
    """A contact-force key that names no contact of the solution (the keys that exist are named)."""

    def __init__(self, key, keys: list[str]):
        super().__init__(f"no contact force {key!r}: the contacts are {keys}")
        self.key = key

    def __str__(self) -> str:  # KeyError would add quotes around the message
        return str(self.args[0])


@dataclass(frozen=True, eq=False)
class ForceKeys:
    """The keys of one contact set: ``pairs`` (contact name, key) in the formulation's order and
    ``alias`` (prefixed name -> key). Read-only, shared by the :class:`ContactForces` of every tick
    with that set (a formulation builds it once per compiled plan)."""

    pairs: tuple[tuple[str, str], ...]
    alias: Mapping[str, str]


def force_keys(names: Sequence[str]) -> ForceKeys:
    """The :class:`ForceKeys` of the contacts ``names``: :func:`frame_key` of each, except where two
    contacts share a frame (those keep their own names)."""
    keys = [frame_key(n) for n in names]
    clash = {k for k in keys if keys.count(k) > 1}
    pairs = tuple((n, n if k in clash else k) for n, k in zip(names, keys))
    return ForceKeys(pairs, MappingProxyType({n: k for n, k in pairs if k != n}))


class ContactForces(Mapping):
    """A read-only mapping ``key -> force`` (N: 3 for a point contact, 12 for a sole's corners, as
    the formulation's blocks), keyed by :func:`frame_key`, the prefixed names accepted too.

    Args:
        values: the solution's blocks by contact name.
        names: the contact names, in the formulation's order (the iteration order).
        keys: their :func:`force_keys`, where the caller keeps them (None: derived from ``names``).
    """

    __slots__ = ("_d", "_alias")

    def __init__(self, values: Mapping[str, np.ndarray], names: Sequence[str], keys: ForceKeys | None = None):
        keys = force_keys(names) if keys is None else keys
        self._d: dict[str, np.ndarray] = {k: values[n] for n, k in keys.pairs}
        self._alias: Mapping[str, str] = keys.alias

    def __getitem__(self, key) -> np.ndarray:
        d = self._d
        if key in d:
            return d[key]
        k = self._alias.get(key) if isinstance(key, str) else None
        if k is None:
            raise UnknownContactError(key, list(d))
        return d[k]

    def __iter__(self) -> Iterator[str]:
        return iter(self._d)

    def __len__(self) -> int:
        return len(self._d)

    def __repr__(self) -> str:
        return f"ContactForces({self._d!r})"
