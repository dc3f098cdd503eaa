"""A self-made stand-in for TF Hub's ``google/delf/1``: a TensorFlow SavedModel with DELF's ``default``
signature (the inputs and outputs VPR_Tutorial's ``DELF`` extractor uses), small seeded weights.

What it keeps of DELF (Noh et al., ICCV 2017; tensorflow/models ``research/delf``): an image pyramid over
``image_scales``, a convolutional feature map per scale, an attention score per feature-map cell, features
whose score reaches ``score_threshold``, the ``max_feature_num`` best-scored ones over all scales, each with
its location (y, x) in the input image's pixels, its scale and score, and a PCA-like reduced ``descriptors``
output. What it does not keep: DELF's ResNet-50 and its trained weights (a two-layer seeded convnet instead),
and its box-based receptive-field centres (the cell centre instead). nvslib's ``hdc-delf`` reads it exactly as
it reads the published module: ``tensorflow_hub.load(folder).signatures["default"]``.
"""

from __future__ import annotations

import io
import tarfile
from pathlib import Path

FEATURE_DIMS = 64
PCA_DIMS = 16
STRIDE = 4


def save_delf_standin(folder: Path, seed: int = 0) -> Path:
    """Write the stand-in SavedModel into ``folder`` (created) and return it."""
    import tensorflow as tf

    class DelfStandIn(tf.Module):
        def __init__(self):
            super().__init__()
            self.conv1 = tf.Variable(tf.random.stateless_normal([5, 5, 3, 32], seed=[seed, 1]) * 0.2)
            self.conv2 = tf.Variable(tf.random.stateless_normal([3, 3, 32, FEATURE_DIMS], seed=[seed, 2]) * 0.1)
            self.attention = tf.Variable(tf.random.stateless_normal([FEATURE_DIMS, 1], seed=[seed, 3]) * 0.2)
            self.pca = tf.Variable(tf.random.stateless_normal([FEATURE_DIMS, PCA_DIMS], seed=[seed, 4]))

        @tf.function(input_signature=[tf.TensorSpec([None, None, 3], tf.float32, name="image"),
                                      tf.TensorSpec([], tf.float32, name="score_threshold"),
                                      tf.TensorSpec([None], tf.float32, name="image_scales"),
                                      tf.TensorSpec([], tf.int32, name="max_feature_num")])
        def default(self, image, score_threshold, image_scales, max_feature_num):
            size = tf.cast(tf.shape(image)[:2], tf.float32)
            arrays = [tf.TensorArray(tf.float32, size=0, dynamic_size=True, infer_shape=False) for _ in range(4)]
            for k in tf.range(tf.shape(image_scales)[0]):
                scale = image_scales[k]
                scaled = tf.image.resize(image[None], tf.cast(tf.round(size * scale), tf.int32))
                x = tf.nn.relu(tf.nn.conv2d(scaled, self.conv1, strides=2, padding="SAME"))
                x = tf.nn.conv2d(x, self.conv2, strides=2, padding="SAME")[0]
                rows, cols = tf.shape(x)[0], tf.shape(x)[1]
                flat = tf.reshape(x, [-1, FEATURE_DIMS])
                score = tf.nn.softplus(tf.matmul(flat, self.attention))[:, 0]
                grid = tf.stack(tf.meshgrid(tf.range(rows), tf.range(cols), indexing="ij"), -1)
                centre = (tf.cast(tf.reshape(grid, [-1, 2]), tf.float32) * STRIDE + (STRIDE - 1) / 2.0) / scale
                parts = (flat, centre, score, tf.fill(tf.shape(score), scale))
                arrays = [a.write(k, part) for a, part in zip(arrays, parts)]
            features, locations, scores, scales = (a.concat() for a in arrays)
            features, locations = tf.reshape(features, [-1, FEATURE_DIMS]), tf.reshape(locations, [-1, 2])
            scores, scales = tf.reshape(scores, [-1]), tf.reshape(scales, [-1])
            keep = scores >= score_threshold
            features, locations = tf.boolean_mask(features, keep), tf.boolean_mask(locations, keep)
            scores, scales = tf.boolean_mask(scores, keep), tf.boolean_mask(scales, keep)
            best = tf.math.top_k(scores, tf.minimum(max_feature_num, tf.shape(scores)[0])).indices
            features = tf.gather(features, best)
            return {"features": features, "locations": tf.gather(locations, best), "scores": tf.gather(scores, best),
                    "scales": tf.gather(scales, best), "descriptors": tf.math.l2_normalize(tf.matmul(features, self.pca), 1)}

    module = DelfStandIn()
    folder = Path(folder)
    tf.saved_model.save(module, str(folder), signatures={"default": module.default})
    return folder


def delf_standin_archive(scratch: Path, seed: int = 0) -> bytes:
    """The stand-in as TF Hub serves a model with ``?tf-hub-format=compressed``: a gzipped tar of the folder."""
    folder = save_delf_standin(Path(scratch) / "delf_standin", seed)
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w:gz") as tar:
        for path in sorted(folder.rglob("*")):
            tar.add(path, arcname=str(path.relative_to(folder)), recursive=False)
    return buffer.getvalue()
