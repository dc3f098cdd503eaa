"""A cache key holds everything that shapes its value: what binding a component to a dataset sets (a frame mask, a
held-out pool, a vocabulary) is part of its ``config_hash`` (in ``config`` or its declared ``bound_state``), for every
registered descriptor and synthesizer. The scan below changes each private attribute a bound component holds and
expects the key to change, so a new component that keeps bound state outside its key fails here."""

from __future__ import annotations

import copy
from dataclasses import replace

import numpy as np
import pytest

from nvslib import descriptors, synthesis

# private attributes that are not state a result depends on, and why
NOT_STATE = {
    "_bound_to": "a mark: the identity of the dataset bound to (its effects are the state below)",
    "_model": "the network built from the weights (named by the configuration's checkpoint)",
    "_depth_model": "GenWarp's depth network, loaded from its checkout (its configuration names it)",
    "_auto_batch": "images per GPU pass: speed only",
    "_delf": "HDC-DELF's network, built from the weights",
    "_device": "where the network runs: speed only",
    "_memory_before": "GPU memory measured for the batch size: speed only",
}
OPTIONS = {"far-place": {"pool": "held-out"}, "densevlad": {"n_words": 4, "training_images": 2, "max_side": 160}}
BOUND = {"warp": {"_frame_mask"}, "genwarp": {"_frame_mask"}, "far-place": {"_pool"}, "densevlad": {"_centroids"}}
COMPONENTS = [(descriptors, n) for n in descriptors.available()] + [(synthesis, n) for n in synthesis.available()]


@pytest.fixture(scope="module")
def corridor_with_pool():
    """Corridor (its scene declares a camera frame) with six of its queries standing in as held-out places."""
    from nvslib import datasets

    ds = datasets.load("corridor", download=False)
    return replace(ds, held_out_paths=ds.query_paths[:6])


def changed(value):
    """``value`` with one part changed: an array's first element, a list rotated."""
    if isinstance(value, np.ndarray):
        other = value.copy()
        other.flat[0] = (not other.flat[0]) if other.dtype == bool else other.flat[0] + 1
        return other
    if isinstance(value, list):
        return value[1:] + value[:1]
    raise AssertionError(f"no way to change a {type(value).__name__}: teach changed() or list it in NOT_STATE")


@pytest.mark.parametrize("registry,name", COMPONENTS, ids=[n for _, n in COMPONENTS])
def test_every_piece_of_bound_state_is_in_the_key(registry, name, corridor_with_pool):
    """Bound to Corridor, each private attribute the component holds (but the marks and models of ``NOT_STATE``)
    changes its ``config_hash`` when changed; the components known to bind state are seen to hold it."""
    bound = registry.get(name, **OPTIONS.get(name, {})).bind(corridor_with_pool)
    state = {a: v for a, v in vars(bound).items() if a.startswith("_") and a not in NOT_STATE and v is not None}
    assert set(state) == BOUND.get(name, set()), state
    for attribute, value in state.items():
        other = copy.copy(bound)
        setattr(other, attribute, changed(value))
        assert other.config_hash != bound.config_hash, f"{name}: {attribute} is not in the cache key"


def test_the_bound_keys_follow_the_dataset(corridor_with_pool):
    """Bound to two datasets that differ in what binding reads (the frame; the pool; the references), the keys
    differ; an unbound component's key is not a bound one's; binding again to the same dataset keeps the key."""
    ds = corridor_with_pool
    no_frame = replace(ds, scene=replace(ds.scene, frame=False))
    other_pool = replace(ds, held_out_paths=ds.query_paths[6:12])
    for name in ("warp", "genwarp"):
        unbound = synthesis.get(name)
        framed, plain = unbound.bind(ds), unbound.bind(no_frame)
        assert framed.frame_mask is not None and plain.frame_mask is None
        assert framed.config_hash != plain.config_hash
        assert framed.bind(ds).config_hash == framed.config_hash
    far = synthesis.get("far-place", pool="held-out")
    one, two = far.bind(ds), far.bind(other_pool)
    assert one.config_hash != two.config_hash
    assert one.bind(other_pool).config_hash == two.config_hash  # a dataset with another pool re-binds
    assert synthesis.get("far-place").bind(ds).config_hash == synthesis.get("far-place").config_hash  # pool="dataset": none
    vlad = descriptors.get("densevlad", **OPTIONS["densevlad"])
    fewer = replace(ds, reference_paths=ds.reference_paths[1:], gt_hard=ds.gt_hard[1:], gt_soft=ds.gt_soft[1:])
    assert vlad.bind(ds).config_hash != vlad.bind(fewer).config_hash
    assert vlad.bind(ds).config_hash != vlad.config_hash
