"""A self-made stand-in for TF Hub's ``google/delf/1``: a TensorFlow SavedModel with DELF's ``default``
signature (the inputs and outputs VPR_Tutorial's ``DELF`` extractor uses), small seeded weights.

What it keeps of DELF (Noh et al., ICCV 2017; tensorflow/models ``research/delf``): an image pyramid over
``image_scales``, a convolutional feature map per scale, an attention score per feature-map cell, features
whose score reaches ``score_threshold``, the ``max_feature_num`` best-scored ones over all scales, each with
its location (y, x) in the input image's pixels, its scale and score, and a PCA-like reduced ``descriptors``
output. What it does not keep: DELF's ResNet-50 and its trained weights (a two-layer seeded convnet instead),
and its box-based receptive-field centres (the cell centre instead). nvslib's ``hdc-delf`` reads it exactly as
it reads the published module: ``tensorflow_hub.load(folder).signatures["default"]``.

``architecture="resnet50"`` gives the published model's cost instead (``benchmarks/learned.py``): DELF's network
at its published size, random weights: ResNet-50 up to ``conv4_block6_out`` (1024 channels, stride 16; tf-keras'
``ResNet50``), the attention head (1x1 conv to 512, ReLU, 1x1 conv to 1, softplus) and a PCA to 40 dimensions.
"""

from __future__ import annotations

import io
import tarfile
from pathlib import Path

FEATURE_DIMS = 64
PCA_DIMS = 16
STRIDE = 4


def save_delf_standin(folder: Path, seed: int = 0, architecture: str = "small") -> Path:
    """Write the stand-in SavedModel into ``folder`` (created) and return it (``architecture``: ``small`` or
    ``resnet50``, the published network's size)."""
    import tensorflow as tf

    dims, pca_dims, stride = (FEATURE_DIMS, PCA_DIMS, STRIDE) if architecture == "small" else (1024, 40, 16)

    class DelfStandIn(tf.Module):
        def __init__(self):
            super().__init__()
            if architecture == "small":
                self.conv1 = tf.Variable(tf.random.stateless_normal([5, 5, 3, 32], seed=[seed, 1]) * 0.2)
                self.conv2 = tf.Variable(tf.random.stateless_normal([3, 3, 32, dims], seed=[seed, 2]) * 0.1)
                self.attention = tf.Variable(tf.random.stateless_normal([dims, 1], seed=[seed, 3]) * 0.2)
            else:
                import tf_keras

                tf_keras.utils.set_random_seed(seed)
                resnet = tf_keras.applications.ResNet50(weights=None, include_top=False, input_shape=(None, None, 3))
                self.trunk = tf_keras.Model(resnet.input, resnet.get_layer("conv4_block6_out").output)
                self.head = tf_keras.Sequential([tf_keras.layers.Conv2D(512, 1, activation="relu"),
                                                 tf_keras.layers.Conv2D(1, 1, activation="softplus")])
                self.head.build((None, None, None, dims))
            self.pca = tf.Variable(tf.random.stateless_normal([dims, pca_dims], seed=[seed, 4]))

        def cells(self, scaled):
            """The feature map's cells, flattened, and their attention scores."""
            if architecture == "small":
                x = tf.nn.relu(tf.nn.conv2d(scaled, self.conv1, strides=2, padding="SAME"))
                x = tf.nn.conv2d(x, self.conv2, strides=2, padding="SAME")[0]
                flat = tf.reshape(x, [-1, dims])
                return x, flat, tf.nn.softplus(tf.matmul(flat, self.attention))[:, 0]
            x = self.trunk(scaled)
            return x[0], tf.reshape(x[0], [-1, dims]), tf.reshape(self.head(x), [-1])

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
                x, flat, score = self.cells(scaled)
                rows, cols = tf.shape(x)[0], tf.shape(x)[1]
                grid = tf.stack(tf.meshgrid(tf.range(rows), tf.range(cols), indexing="ij"), -1)
                centre = (tf.cast(tf.reshape(grid, [-1, 2]), tf.float32) * stride + (stride - 1) / 2.0) / scale
                parts = (flat, centre, score, tf.fill(tf.shape(score), scale))
                arrays = [a.write(k, part) for a, part in zip(arrays, parts)]
            features, locations, scores, scales = (a.concat() for a in arrays)
            features, locations = tf.reshape(features, [-1, dims]), tf.reshape(locations, [-1, 2])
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
