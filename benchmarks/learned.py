"""Per-image cost of every learned descriptor at its upstream input size, as a ratio to SAD, on this machine.

Each network is built at its published architecture (the release checkpoints' shapes, as
tests/test_modern.py checks them against the weights table) with random weights: the cost of a forward pass
does not depend on the values. Images are 480x640 (GardensPoint's and ESSEX3IN1's size class); every
descriptor resizes them as its upstream extractor does. Per descriptor, in a fresh process (so that
peak memory is its own): seconds per image (best of two passes over the images, after one warm-up
image), matching time per image pair where the method has its own matcher (Patch-NetVLAD), and peak
resident memory (CPU) or peak allocated GPU memory (CUDA). SAD is measured in the same run, on the
same images, as the unit. HDC-DELF runs a SavedModel with DELF's signature and the published network's
size (``tests/delf_standin.py``, ``architecture="resnet50"``: ResNet-50 to conv4, the attention head, PCA to 40)
through ``tensorflow_hub``, as nvslib loads the published module; it needs TensorFlow (``pip install
'nvslib[tf]'``), without which its line says so.

Run: .venv/bin/python benchmarks/learned.py [--device cpu|cuda] [--images 3]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # conftest.place_image: the tests' images

CASES = {  # descriptor name and options -> the full-size network's state of the release shapes
    "alexnet": ({}, "alexnet"), "cosplace": ({}, "cosplace"), "eigenplaces": ({}, "cosplace"),
    "netvlad": ({}, "patchnetvlad"), "patchnetvlad": ({}, "patchnetvlad"), "megaloc": ({}, "megaloc"),
    "boq": ({}, "boq-dinov2"), "boq (ResNet-50)": ({"backbone": "resnet50"}, "boq-resnet50"), "salad": ({}, "salad"),
}


def images(n: int, seed: int = 0) -> list[np.ndarray]:
    from conftest import place_image

    rng = np.random.default_rng(seed)
    return [place_image(rng, (480, 640)) for _ in range(n + 1)]


def release_state(kind: str) -> dict:
    """The state dict (or the part of it that fixes the shapes) of the full-size published network."""
    import torchvision

    from nvslib.descriptors.nets.geolocalization import GeoLocalizationNet
    from nvslib.descriptors.nets.patchnetvlad import PatchNetVLADNet

    if kind == "alexnet":
        return torchvision.models.alexnet(weights=None).state_dict()
    if kind == "cosplace":
        return GeoLocalizationNet(2048).state_dict()
    if kind == "patchnetvlad":
        return PatchNetVLADNet(512, 16).state_dict()
    import torch

    from nvslib.descriptors.nets.boq import BagOfQueries
    from nvslib.descriptors.nets.dinov2 import DinoV2
    from nvslib.descriptors.nets.sinkhorn import SinkhornAggregator

    net = torch.nn.Module()
    if kind == "megaloc":
        net.backbone = DinoV2(mask_token=False)
        net.aggregator = torch.nn.Module()
        net.aggregator.agg = SinkhornAggregator(768, 64, 256, 256, 512)
        net.aggregator.linear = torch.nn.Linear(64 * 256 + 256, 8448)
    elif kind == "salad":
        net.backbone = torch.nn.Module()
        net.backbone.model = DinoV2()
        net.aggregator = SinkhornAggregator(768, 64, 128, 256, 512)
    elif kind == "boq-dinov2":
        net.backbone = torch.nn.Module()
        net.backbone.dino = DinoV2()
        net.aggregator = BagOfQueries(768, 384, 64, 2, 32)
    else:  # boq-resnet50: the backbone is torchvision's; the state fixes the aggregator
        net.aggregator = BagOfQueries(1024, 512, 64, 2, 32)
    return net.state_dict()


def best_of(fn, repeats: int = 2) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def measure_delf(n: int, queue) -> None:
    """Runs in its own process: hdc-delf on a DELF-sized SavedModel read through tensorflow_hub."""
    import os
    import tempfile

    from delf_standin import save_delf_standin

    from nvslib import descriptors
    from nvslib.descriptors.weights import WEIGHTS

    with tempfile.TemporaryDirectory() as folder:
        os.environ["NVSLIB_WEIGHTS"] = folder
        save_delf_standin(Path(folder) / WEIGHTS["delf"].filename, architecture="resnet50")
        d = descriptors.get("hdc-delf")
        imgs = images(n)
        d.describe(imgs[:1])  # warm-up (loads the module)
        seconds = best_of(lambda: d.describe(imgs[1:])) / n
    queue.put((seconds, float("nan"), resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024))


def measure(label: str, device: str, n: int, queue) -> None:
    """Runs in its own process: build, warm up, time describe (and match), report peak memory."""
    import torch

    from nvslib import descriptors

    options, kind = CASES[label]
    name = label.split(" ")[0]
    d = descriptors.get(name, device=device, **options)
    torch.manual_seed(0)
    net = d.build(release_state(kind))
    for p in net.parameters():
        torch.nn.init.normal_(p, std=0.02)
    d._model, d._device = net.to(device).eval(), device
    imgs = images(n)
    d.describe(imgs[:1])  # warm-up
    if device == "cuda":
        torch.cuda.synchronize()
        torch.cuda.reset_peak_memory_stats()
    feats = []
    seconds = best_of(lambda: feats.append(d.describe(imgs[1:]))) / n
    match = float("nan")
    if name == "patchnetvlad":
        match = best_of(lambda: d.similarity(feats[-1], feats[-1])) / n**2
    peak = (torch.cuda.max_memory_allocated() / 2**20 if device == "cuda"
            else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    queue.put((seconds, match, peak))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    parser.add_argument("--images", type=int, default=3)
    parser.add_argument("--only", nargs="*", default=[*CASES, "hdc-delf"], help="descriptors to measure (default: all)")
    args = parser.parse_args()
    from nvslib import descriptors

    imgs = images(args.images)
    sad = descriptors.get("sad")
    sad.describe(imgs[:1])
    unit = best_of(lambda: sad.describe(imgs[1:]), repeats=5) / args.images
    import torch

    print(f"{args.images} images of 480x640 on {args.device} ({torch.get_num_threads()} threads); "
          f"SAD {unit * 1e3:.2f} ms an image (the unit)")
    print(f"{'descriptor':18s} {'s/image':>9s} {'x SAD':>9s} {'match s/pair':>13s} {'peak MiB':>9s}")
    context = mp.get_context("spawn")
    labels = [c for c in [*CASES, "hdc-delf"] if c in args.only or c.split(" ")[0] in args.only]
    for label in labels:
        if label == "hdc-delf":
            try:
                import tensorflow_hub  # noqa: F401
            except ImportError:
                print("hdc-delf           not measured: needs TensorFlow (pip install 'nvslib[tf]')")
                continue
            if args.device == "cuda":
                print("hdc-delf           on the CPU (nvslib runs DELF where TensorFlow puts it)")
        queue = context.Queue()
        target, task = (measure_delf, (args.images, queue)) if label == "hdc-delf" else (measure, (label, args.device, args.images, queue))
        process = context.Process(target=target, args=task)
        process.start()
        process.join()
        if process.exitcode != 0:
            print(f"{label:18s} failed (exit code {process.exitcode})")
            continue
        seconds, match, peak = queue.get()
        matching = f"{match:13.3f}" if match == match else f"{'-':>13s}"
        print(f"{label:18s} {seconds:9.2f} {seconds / unit:9.0f} {matching} {peak:9.0f}")


if __name__ == "__main__":
    main()
