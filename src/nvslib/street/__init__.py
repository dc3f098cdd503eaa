"""The rendered town: a street network with exact geometry that nvslib lays out from a seed and ray-casts itself,
so every novel view has its exact truth, under two conditions of light.

* :mod:`~nvslib.street.layout`: the route (straights, bends both ways, side streets) and what stands along it
  (buildings of varied width, height and setback with gaps; trees, lamp posts, signs, parked cars);
* :mod:`~nvslib.street.raycast`: the exact ray caster (numba; a uniform grid over the ground);
* :mod:`~nvslib.street.shading`: materials (scikit-image's photographs, windows, road markings) and light (the
  day's, and dusk's at a named strength, with cast shadows and lit windows);
* :mod:`~nvslib.street.renderer`: an image and its depth from any pose;
* :mod:`~nvslib.street.traverse`: the dataset: places 3 m apart, two traverses, held-out places; the cameras
  raised above them (:func:`climb`, :func:`aerial_pose`).

Not a paper dataset; see :data:`nvslib.datasets.DATASETS` ``"rendered"``.
"""

from .layout import GROUND_Y, TownSpec, town
from .renderer import SKY_DEPTH, render
from .shading import DAY, DUSK, Condition, condition
from .traverse import (
                       AIM_AHEAD,
                       HELD_OUT,
                       PLACES,
                       QUERY_LATERAL,
                       QUERY_STRENGTH,
                       SHAPE,
                       SOFT_ROWS,
                       SPACING,
                       YAW_JITTER,
                       aerial_pose,
                       along,
                       climb,
                       contains,
                       exact_view,
                       intrinsics_of,
                       place_pose,
                       query_yaw,
                       scene_prior,
                       traverse_pose,
                       true_depth,
                       write_images,
)

VERSION = 5  # the rendered images: 5 = the town (4: its first calibration; 3: the curved street of nvslib 0.3); RenderedSource.version follows it

__all__ = ["AIM_AHEAD", "Condition", "DAY", "DUSK", "GROUND_Y", "HELD_OUT", "PLACES", "QUERY_LATERAL", "QUERY_STRENGTH", "SHAPE",
           "SKY_DEPTH", "SOFT_ROWS", "SPACING", "TownSpec", "VERSION", "YAW_JITTER", "aerial_pose", "along", "climb", "condition", "contains", "exact_view",
           "intrinsics_of", "place_pose", "query_yaw", "render", "scene_prior", "town", "traverse_pose", "true_depth",
           "write_images"]
