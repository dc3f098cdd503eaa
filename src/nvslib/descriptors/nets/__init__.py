"""The learned descriptors' networks as PyTorch modules, with their published checkpoints' module names.

Each module here imports torch at the top; the descriptor files import them
only when a model is built, so ``import nvslib`` stays light. Every network is a
module-level class: built networks pickle (a grid with a learned descriptor runs
under every joblib backend and under Dask).

* :mod:`.layers`: the small layers the networks share (``L2Norm``, ``GeM``, ``Flatten``).
* :mod:`.geolocalization`: CosPlace's and EigenPlaces' ``GeoLocalizationNet``.
* :mod:`.patchnetvlad`: Patch-NetVLAD's VGG-16 + (Patch)NetVLAD + WPCA.
* :mod:`.dinov2`: DINOv2's ViT (MegaLoc, BoQ, SALAD).
* :mod:`.sinkhorn`: SALAD's optimal-transport aggregation (also MegaLoc's).
* :mod:`.boq`: the Bag-of-Queries aggregator.
* :mod:`.vpr`: the backbone + aggregator wrappers of MegaLoc, BoQ and SALAD.
"""
