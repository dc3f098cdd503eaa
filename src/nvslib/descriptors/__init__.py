"""Image descriptors behind one registry.

>>> from nvslib import descriptors
>>> descriptors.available()[:3]
['sad', 'hog', 'hdc-sift']
>>> sad = descriptors.get("sad")

Weight-free: ``sad``, ``hog``, ``cohog``, ``densevlad`` (its vocabulary is learned
from the dataset's reference images), ``hdc-sift``. Learned (need PyTorch and
published weights, downloaded on first use): the paper's ``alexnet``, ``netvlad``,
``patchnetvlad``, ``cosplace``, ``eigenplaces``, ``hdc-delf`` (TensorFlow), and
today's ``megaloc``, ``boq``, ``salad``.
"""

from . import sad, hog, cohog, densevlad, hdc  # noqa: F401,I001  (registration order = listing order)
from . import alexnet, cosplace, netvlad, delf, megaloc, boq, salad  # noqa: F401,I001  (one module per method)
from .base import DESCRIPTORS, GROUPS, Descriptor, available, get, l2_normalize, register, select, with_tags

__all__ = ["DESCRIPTORS", "Descriptor", "GROUPS", "available", "get", "l2_normalize", "register", "select",
           "with_tags"]
