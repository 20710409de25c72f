"""Spatial math: rotation and position parametrizations, rate maps (E matrices),
unit quaternions ([w, x, y, z]) and homogeneous transforms (docs/theory.md §1, §11.1).

See :mod:`wbc.spatial.rotations`, :mod:`wbc.spatial.positions` and
:mod:`wbc.spatial.transforms` for the math and the common misprints corrected.
"""

from .positions import *  # noqa: F401,F403
from .positions import __all__ as _pos_all
from .rotations import *  # noqa: F401,F403
from .rotations import __all__ as _rot_all
from .transforms import *  # noqa: F401,F403
from .transforms import __all__ as _tf_all

__all__ = list(_rot_all) + list(_pos_all) + list(_tf_all)
