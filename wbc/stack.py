"""A stack of tasks: an ordered list of levels, each with tasks (weighted) and inequalities.

Level 0 has the highest priority. Tasks on one level share it with weights (equal-weight /
weighted least squares, docs/theory.md §3.2); levels below are solved in the optimal set of the levels
above (strict priority). Tasks can be added, removed and re-weighted between control steps; the
solver objects are kept (their sizes follow).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import ConfigError
from .tasks.base import Constraint, Task


@dataclass
class Level:
    name: str
    tasks: list[Task] = field(default_factory=list)
    constraints: list[Constraint] = field(default_factory=list)


class Stack:
    """Ordered levels of tasks. ``Stack([[t1, t2], [t3]])`` puts t1, t2 above t3."""

    def __init__(self, levels: list[list[Task | Constraint]] | None = None):
        self.levels: list[Level] = []
        #: bumped by every structural change (add, remove, move): the formulations recompile their plan
        self.version = 0
        for i, items in enumerate(levels or []):
            for it in items:
                self.add(it, level=i)

    def _level(self, i: int) -> Level:
        if i < 0:
            raise ConfigError(f"level index must be >= 0, got {i}")
        while len(self.levels) <= i:
            self.levels.append(Level(f"level{len(self.levels)}"))
        return self.levels[i]

    def add(self, item: Task | Constraint, level: int = 0, weight: float | np.ndarray | None = None) -> Task | Constraint:
        if not isinstance(item, (Task, Constraint)):
            raise ConfigError(f"cannot add {item!r} to a stack: not a Task or Constraint")
        if self.find(item.name) is not None:
            raise ConfigError(f"the stack already has a task named {item.name!r}")
        lv = self._level(level)
        if isinstance(item, Task):
            if weight is not None:
                item.weight = weight
            lv.tasks.append(item)
        else:
            lv.constraints.append(item)
        self.version += 1
        return item

    def find(self, name: str) -> tuple[int, Task | Constraint] | None:
        for i, lv in enumerate(self.levels):
            for it in (*lv.tasks, *lv.constraints):
                if it.name == name:
                    return i, it
        return None

    def get(self, name: str) -> Task | Constraint:
        hit = self.find(name)
        if hit is None:
            raise ConfigError(f"no task named {name!r} in the stack; tasks: {self.names()}")
        return hit[1]

    def remove(self, name: str) -> Task | Constraint:
        i, it = self.find(name) or (None, None)
        if it is None:
            raise ConfigError(f"no task named {name!r} in the stack; tasks: {self.names()}")
        lv = self.levels[i]
        if it in lv.tasks:
            lv.tasks.remove(it)
        else:
            lv.constraints.remove(it)
        self.version += 1
        return it

    def set_weight(self, name: str, weight) -> None:
        it = self.get(name)
        if not isinstance(it, Task):
            raise ConfigError(f"{name!r} is a constraint; constraints have no weight")
        it.weight = weight

    def move(self, name: str, level: int) -> None:
        it = self.remove(name)
        self.add(it, level)

    def names(self) -> list[str]:
        return [it.name for lv in self.levels for it in (*lv.tasks, *lv.constraints)]

    def __iter__(self):
        return iter(self.levels)

    def __len__(self) -> int:
        return len(self.levels)

    def __repr__(self) -> str:
        body = "; ".join(f"{lv.name}: {[t.name for t in (*lv.tasks, *lv.constraints)]}" for lv in self.levels)
        return f"Stack({body})"
