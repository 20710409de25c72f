"""Tasks: one concept per file. Each yields rows at the velocity or the acceleration level."""

from .base import Constraint, Task
from .collision import CollisionAvoidance, Shape
from .com import ComTask
from .frame import FrameOrientationTask, FramePoseTask, FramePositionTask, RelativeFrameTask
from .limits import JointLimits, JointVelocityLimits
from .momentum import MomentumTask
from .posture import PostureTask

__all__ = [
    "Task", "Constraint", "FramePoseTask", "FramePositionTask", "FrameOrientationTask",
    "RelativeFrameTask", "ComTask", "PostureTask", "MomentumTask", "JointLimits", "JointVelocityLimits",
    "CollisionAvoidance", "Shape",
]
