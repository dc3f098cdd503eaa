"""Novel view synthesis behind one interface.

>>> from nvslib import synthesis
>>> synthesis.available()
['identity', 'far-place', 'genwarp', 'warp']
>>> view = synthesis.get("warp", depth="box").synthesize(img, synthesis.Viewpoint(5, 5, 0.1))  # doctest: +SKIP
>>> warp = synthesis.get("warp").bind(corridor)  # the dataset's depth prior and camera frame  # doctest: +SKIP
"""

from . import depth, frame, genwarp, warp  # noqa: F401  (registration)
from .base import SYNTHESIZERS, Synthesizer, View, save_view
from .camera import (
    DEFAULT_FOVY_DEG,
    LEVELS,
    PRESETS,
    CameraMove,
    Lift,
    Motion,
    Viewpoint,
    camera_center,
    intrinsics,
    opengl_relative_view,
    relative_pose,
    sample_viewpoints,
    viewpoint_for,
)

get = SYNTHESIZERS.get
available = SYNTHESIZERS.available

__all__ = [
    "CameraMove", "DEFAULT_FOVY_DEG", "LEVELS", "Lift", "Motion", "PRESETS", "SYNTHESIZERS", "Synthesizer", "View", "Viewpoint", "available",
    "camera_center", "get", "intrinsics", "opengl_relative_view", "relative_pose", "sample_viewpoints",
    "save_view", "viewpoint_for",
]
