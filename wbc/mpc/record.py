"""The MPC's predictions over a run, one entry per solve, for the recording, the plots and the playback.

Each solve of :class:`wbc.mpc.planner.MPCPlanner` appends its time ``t`` [s], its forces
``f_k,i`` (N x n_feet x 3, world, N; step k holds ``[t + k dt, t + (k+1) dt)``) and its states
``x_0 .. x_N`` (N+1 x 13: roll, pitch, yaw, CoM x, y, z, world angular velocity, CoM velocity, g;
``x_0`` the measured state the solve started from). The entry keeps the solution's own arrays (one
list append per solve, no copy: the solver allocates new arrays every solve).

:meth:`PredictionLog.arrays` stacks them (the run's ``log``: ``mpc_t``, ``mpc_forces``,
``mpc_states``, ``mpc_ok``); :meth:`PredictionLog.at` gives, for each tick time, the index of the
solve whose prediction the whole-body controller followed then (the last one at or before it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError


@dataclass
class PredictionLog:
    """The solves of a run (module docstring): ``t`` (s), ``forces``, ``states``, ``ok`` per solve."""

    t: list = field(default_factory=list)
    forces: list = field(default_factory=list)
    states: list = field(default_factory=list)
    ok: list = field(default_factory=list)

    def append(self, t: float, forces: np.ndarray, states: np.ndarray, ok: bool) -> None:
        """One solve at ``t``: its forces (N x n_feet x 3) and states (N+1 x 13)."""
        self.t.append(float(t))
        self.forces.append(forces)
        self.states.append(states)
        self.ok.append(bool(ok))

    def __len__(self) -> int:
        return len(self.t)

    def arrays(self, t_end: float | None = None) -> dict[str, np.ndarray]:
        """The solves (those at or before ``t_end`` if given) as stacked arrays: ``mpc_t`` (S,),
        ``mpc_forces`` (S, N, n_feet, 3), ``mpc_states`` (S, N+1, 13), ``mpc_ok`` (S,)."""
        n = len(self.t) if t_end is None else int(np.searchsorted(self.t, t_end + 1e-12, side="right"))
        if n == 0:
            raise InputError("the MPC made no solve: there is no prediction to record")
        return {"mpc_t": np.asarray(self.t[:n]), "mpc_forces": np.stack(self.forces[:n]),
                "mpc_states": np.stack(self.states[:n]), "mpc_ok": np.asarray(self.ok[:n])}

    @staticmethod
    def at(mpc_t: np.ndarray, t: np.ndarray) -> np.ndarray:
        """For each time of ``t``, the index into ``mpc_t`` of the last solve at or before it (0 before
        the first solve)."""
        idx = np.searchsorted(np.asarray(mpc_t), np.asarray(t) + 1e-12, side="right") - 1
        return np.maximum(idx, 0)
