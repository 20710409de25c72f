"""Plants: simulators the controllers run against (MuJoCo, built from the Pinocchio model)."""

from .mujoco_plant import MujocoPlant

__all__ = ["MujocoPlant"]
