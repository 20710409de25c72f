"""The summary part of a sweep's row: a :func:`wbc.run.simulate` summary flattened to the columns of
``runs.parquet`` (:mod:`wbc.sweep.results`), in the worker that ran it (:mod:`wbc.sweep.engine`)."""

from __future__ import annotations

import math
from typing import Any

#: (column, pyarrow type name) of the summary part of a row
SUMMARY_COLUMNS: tuple[tuple[str, str], ...] = (
    ("fell", "bool"), ("sim_duration_s", "float64"), ("distance_m", "float64"),
    ("mean_vx", "float64"), ("mean_vy", "float64"), ("mean_wz", "float64"), ("speed_error", "float64"),
    ("turn_rate_error", "float64"), ("base_height_min", "float64"), ("base_height_max", "float64"),
    ("base_height_settled_min", "float64"), ("base_height_settled_max", "float64"),
    ("solver_failures", "int64"), ("contact_switches", "int64"), ("step_time_us_median", "float64"),
    ("step_time_us_p90", "float64"), ("step_time_us_max", "float64"), ("max_tau_over_limit", "float64"),
    ("max_friction_cone_violation_N", "float64"), ("sim_wall_time_s", "float64"),
)

def flatten_summary(s: dict[str, Any]) -> dict[str, Any]:
    """The :data:`SUMMARY_COLUMNS` of a :func:`wbc.run.simulate` summary."""
    ms, cs, bh, st = s["mean_speed"], s["commanded_speed"], s["base_height"], s["step_time_us"]
    return {
        "fell": bool(s["fell"]), "sim_duration_s": float(s["duration_s"]), "distance_m": float(s["distance_m"]),
        "mean_vx": float(ms["vx"]), "mean_vy": float(ms["vy"]), "mean_wz": float(ms["wz"]),
        "speed_error": math.hypot(ms["vx"] - cs["vx"], ms["vy"] - cs["vy"]),
        "turn_rate_error": float(ms["wz"] - cs["wz"]),
        "base_height_min": float(bh["min"]), "base_height_max": float(bh["max"]),
        "base_height_settled_min": float(bh["settled_min"]), "base_height_settled_max": float(bh["settled_max"]),
        "solver_failures": int(s["solver_failures"]), "contact_switches": int(s["contact_switches"]),
        "step_time_us_median": float(st["median"]), "step_time_us_p90": float(st["p90"]),
        "step_time_us_max": float(st["max"]), "max_tau_over_limit": float(s["max_tau_over_limit"]),
        "max_friction_cone_violation_N": float(s["max_friction_cone_violation_N"]),
        "sim_wall_time_s": float(s["wall_time_s"]),
    }
