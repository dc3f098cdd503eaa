"""What a build needs before its chapters run: each missing dataset and checkpoint fetched once, the plan of what
the chapters will compute (and the profile that fits the budget), and the summary the first page includes."""

from __future__ import annotations

import json
import os
from pathlib import Path

from .. import datasets as datasets_module
from .. import descriptors as descriptors_module
from ..errors import NvslibError
from .chapter import load_datasets, load_descriptors
from .profiles import PROFILE_ORDER, PROFILES, chapters_of, inputs_of
from .runner import seconds_of_chapter_start


def fetch_inputs(dataset_names, descriptor_names, record: Path) -> dict[str, str]:
    """Fetch each missing dataset and checkpoint once, before chapters run side by side.

    Prints one line per thing that could not be had and writes ``{what: why}`` to
    ``record``, which the chapters read (:data:`UNAVAILABLE_ENV`) instead of trying again.
    """
    from ..descriptors.weights import fetch
    from ..paths import offline

    failed: dict[str, str] = {}
    for name in dataset_names:
        try:
            datasets_module.load(name)
        except NvslibError as exc:
            failed[f"dataset:{name}"] = str(exc)
            reason = str(exc).split(";")[0]
            print(f"[book] dataset {name}: not available, its chapters say so ({reason[:137] + '...' if len(reason) > 140 else reason})",
                  flush=True)
    keys = dict.fromkeys(k for n in descriptor_names for k in descriptors_module.get(n).weights)
    for key in keys:
        try:
            fetch(key)
        except NvslibError as exc:
            failed[f"weights:{key}"] = str(exc)
    weights_missing = [k.split(":", 1)[1] for k in failed if k.startswith("weights:")]
    if weights_missing:
        why = "offline (NVSLIB_OFFLINE is set)" if offline() else "download failed; see the chapters' provenance boxes"
        print(f"[book] weights not available ({why}): {', '.join(weights_missing)}; those descriptors are n/a", flush=True)
    record.parent.mkdir(parents=True, exist_ok=True)
    record.write_text(json.dumps(failed, indent=1, sort_keys=True))
    return failed


def chapter_thread_count(jobs: int) -> int:
    """The threads each chapter runs with when ``jobs`` run side by side (what the build gives them)."""
    return max(1, (os.cpu_count() or 1) // max(1, jobs))


def plan_lines(chapters: list[dict], jobs: int | None = None, measured: dict[str, float] | None = None,
               start_s: float | None = None):
    """The cost plan's lines (:func:`nvslib.plan.build_plan`) of ``chapters``, calibrating descriptors as needed
    with the threads each chapter will have when ``jobs`` run side by side (:func:`chapter_thread_count`; ``None``:
    this process's); nothing is downloaded (the rendered street is made, once, as the build would). Work that
    chapters share is counted once, in the order the build will launch them (:func:`nvslib.scheduling.launch_order` by
    ``measured``, the last build's seconds, else the plan's), by the chapters that started before
    (:func:`nvslib.scheduling.schedule`, which keeps chapters that share work apart where it can,
    :func:`nvslib.scheduling.shared_once`). ``start_s``: a chapter's start in seconds, measured by the caller
    (:func:`nvslib.book.runner.seconds_of_chapter_start`, a cost of the machine that runs the chapters); ``None``
    measures it here, which a dask worker cannot (its nanny makes it a daemonic process, which may not start the
    stub chapters' processes): :func:`cluster_plan_line` passes the building machine's."""
    from contextlib import nullcontext

    from .. import calibration
    from ..scheduling import (
        SHARED_BASES,
        after_bases,
        chapter_seconds,
        launch_order,
        schedule,
        shared_bases,
        shared_once,
        sharing,
        slots_of,
    )

    with calibration.chapter_threads(chapter_thread_count(jobs)) if jobs else nullcontext():
        lines = _plan_lines(chapters, min(jobs or 1, len(chapters) or 1), start_s)
    slots = {c["name"]: slots_of(c, jobs or 1) for c in chapters}
    lines = shared_bases(lines) + lines  # computed first, on every slot
    order = launch_order(slots, measured or {}, after_bases(lines))
    order, slots = [SHARED_BASES, *order], {SHARED_BASES: jobs or 1, **slots}
    first = chapter_seconds(shared_once(lines, order))  # in order only: each chapter's time, to schedule them
    if SHARED_BASES in first:
        first[SHARED_BASES] /= jobs or 1
    return shared_once(lines, order, schedule(order, {**first, **(measured or {})}, slots, jobs or 1, sharing(lines)))


def compute_shared_bases(lines, jobs: int) -> float:
    """Compute the plan's :data:`~nvslib.scheduling.SHARED_BASES` lines (each a dataset's base features and matrix
    under one descriptor, :func:`nvslib.experiment.base_similarity`, into the cache) in ``jobs`` processes, before
    any chapter; returns the seconds it took (0 with nothing to compute)."""
    import time

    from joblib import Parallel, delayed

    from ..scheduling import SHARED_BASES

    todo = [(line.dataset, line.descriptor) for line in lines if line.chapter == SHARED_BASES]
    if not todo:
        return 0.0
    start = time.perf_counter()
    processes = max(1, min(jobs, len(todo)))
    Parallel(n_jobs=processes)(delayed(_compute_base)(dataset, descriptor, chapter_thread_count(processes))
                               for dataset, descriptor in todo)
    return time.perf_counter() - start


def _compute_base(dataset: str, descriptor: str, threads: int) -> None:
    """One shared base into the cache, with the threads a chapter would have."""
    from .. import calibration
    from ..experiment import base_similarity

    with calibration.chapter_threads(threads):
        ds = datasets_module.load(dataset, download=False)
        (usable,), _ = load_descriptors([descriptor])
        base_similarity(ds, usable.bind(ds), progress=False)


def _plan_lines(chapters: list[dict], side_by_side: int = 1, start_s: float | None = None):
    from .. import plan

    names, used = inputs_of(chapters)
    generated = [n for n, s in datasets_module.registered().items() if s.generated]  # rendered here, not downloaded
    loaded, _ = load_datasets([n for n in names if n not in generated], download=False)
    loaded += load_datasets([n for n in names if n in generated])[0]  # a study loads what else it needs (the town)
    usable, _ = load_descriptors(used)
    if start_s is None:
        start_s = seconds_of_chapter_start(side_by_side) if chapters else 0.0
    return plan.build_plan(chapters, {d.name: d for d in loaded}, {d.name: d for d in usable}, start_s)


def cluster_needs(chapters: list[dict]) -> dict:
    """What every worker of a cluster must have for ``chapters``: the checkpoints of the descriptors that will run
    (those present here) and GenWarp's checkout when a chapter synthesises with it."""
    _, used = inputs_of(chapters)
    usable, _ = load_descriptors(used)
    genwarp = any(c.get("parameters", {}).get("synthesizer_name") == "genwarp" or c.get("parameters", {}).get("genwarp")
                  for c in chapters)
    return {"weights": sorted({k for d in usable for k in d.weights}), "genwarp": bool(genwarp)}


def check_cluster(address: str, chapters: list[dict] | None = None) -> dict:
    """Connect to the scheduler at ``address`` and check its workers (:func:`nvslib.cluster.check_workers`: version,
    shared data and cache folders, and with ``chapters`` what they need); returns the cluster's facts with its
    address, which every chapter's provenance box names (``$NVSLIB_CLUSTER``)."""
    from ..cluster import CLUSTER_ENV, check_workers, connect

    facts = {"scheduler": address, **check_workers(connect(address), cluster_needs(chapters) if chapters else {})}
    os.environ[CLUSTER_ENV] = json.dumps(facts)
    return facts


def cluster_plan_line(address: str, chapters: list[dict], facts: dict, local_lines, jobs: int) -> str:
    """The plan on the cluster beside the local one: the same lines calibrated on a worker (there, once, cached in
    the shared cache), spread over the workers' threads (a task per thread), against this machine's ``jobs``
    chapters at a time. What depends on the worker (per image, view, pair) is measured there; a chapter's start is a
    cost of this machine, which runs the chapters, so its measure here is sent along (a worker under a nanny is a
    daemonic process and may not start processes of its own)."""
    from .. import plan
    from ..cluster import connect

    client = connect(address)
    start_s = seconds_of_chapter_start(min(jobs, len(chapters) or 1)) if chapters else 0.0
    remote = client.submit(plan_lines, chapters, start_s=start_s, pure=False).result()
    cluster_min = plan.total_seconds(remote) / 60 / max(1, facts["threads"])
    local_min = plan.total_seconds(local_lines) / 60 / max(1, jobs)
    return (f"[plan] on the cluster {address} ({facts['workers']} workers, {facts['threads']} threads, {facts['gpus']} GPUs): "
            f"about {cluster_min:.0f} min ({plan.total_seconds(remote) / 60:.0f} min of work calibrated on a worker, over its "
            f"{facts['threads']} threads); on this machine alone: about {local_min:.0f} min on {jobs} chapters at a time")


def not_counted(chapters: list[dict]) -> str:
    """The plan's closing line with ``--plan`` (which downloads nothing): the datasets and descriptors it could not
    count because their files are not on disk, which ``make book`` downloads before it plans."""
    names, used = inputs_of(chapters)
    datasets_missing = [n for n in names if not datasets_module.is_folder(n) and not datasets_module.spec(n).generated
                        and not datasets_module.spec(n).is_present()]
    weights_missing = list(load_descriptors(used)[1])
    if not datasets_missing and not weights_missing:
        return "[plan] every dataset and weights file is on disk: nothing is left out"
    parts = ([f"datasets {', '.join(datasets_missing)}"] if datasets_missing else []) + (
        [f"descriptors {', '.join(weights_missing)} (weights not on disk)"] if weights_missing else [])
    return (f"[plan] not counted: {'; '.join(parts)}. `make book` downloads them first (where the network allows) "
            "and counts them in its plan before any chapter runs")


def choose_profile(spec: Path, only: list[str] | None, jobs: int, budget_min: float, descriptors=(),
                   datasets=()) -> tuple[str, dict[str, float]]:
    """The largest profile whose estimated chapter time (on ``jobs`` chapters at a time) fits ``budget_min``
    minutes, and every profile's estimate (the schedule's wall time); ``quick`` when none fits."""
    from ..scheduling import wall_seconds

    estimates = {}
    for profile in PROFILE_ORDER:
        lines = plan_lines(chapters_of(spec, only, profile, descriptors, datasets), jobs)
        estimates[profile] = wall_seconds(lines, jobs) / 60
        if estimates[profile] <= budget_min:
            return profile, estimates
    return PROFILE_ORDER[-1], estimates


def shown_path(path: Path) -> str:
    """How a page shows a folder of the builder's machine: relative to the book's root or as ``~/...`` where it lies
    below either, else only its name (a published book shows no one's file system)."""
    from .runner import book_root

    path = Path(path)
    for base, prefix in ((book_root(), ""), (Path.home(), "~/")):
        try:
            return prefix + str(path.relative_to(base))
        except ValueError:
            continue
    return f".../{path.name}"


def write_build_summary(chapters: list[dict], profile: str, out: Path) -> None:
    """``book/results/build.md``, included by the first page: the profile, and which datasets and descriptors
    this build computed."""
    names, used = (set(x) for x in inputs_of(chapters))
    rows = []
    for name, ds in datasets_module.registered().items():
        if name not in names:
            continue
        if ds.factory is not None:
            where = f"made by the plugin {ds.plugin}, not in the paper"
        elif not ds.is_present():
            where = "**not on this machine**: `n/a` in every table (downloaded on first use with network access)"
        elif ds.is_bundled_copy():
            where = "bundled with nvslib"
        elif ds.generated:
            where = f"rendered by nvslib ({ds.source.n} places), not in the paper"
        else:
            where = f"from `{ds.path()}`"
        rows.append(f"| {ds.title} | {where} |")
    rows += [f"| {datasets_module.name_of(n)} | your dataset folder `{shown_path(datasets_module.folder_of(n))}`, not in "
             "the paper |" for n in sorted(names) if datasets_module.is_folder(n)]
    order = [n for n in descriptors_module.available() if n in used]
    computed = [n for n in order if descriptors_module.get(n).weights_present()]
    absent = [n for n in order if n not in computed]
    text = [f"Profile: **{profile}** ({PROFILES[profile]}); `make book BOOK_ARGS=\"--profile full\"` chooses another.", "",
            "Datasets in this build:", "", "| dataset | this build |", "|---|---|", *rows, "",
            f"Descriptors computed: {', '.join(f'`{n}`' for n in computed) or 'none'}."]
    if absent:
        text.append(f"Descriptors not computed (their published weights are not on this machine; `n/a` cells): "
                    f"{', '.join(f'`{n}`' for n in absent)}.")
    text += ["", "Whether Corridor with SAD reproduced the paper's 0.293 is stated at the top of "
             "[Table I](results/01_baseline.ipynb)."]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(text) + "\n")


def registry_tables() -> str:
    """The first page's tables, from the registries (plugins included): each dataset's scene prior and ground-truth
    rule, and each descriptor's group, tags and weights."""
    from ..descriptors.catalog import group_of

    specs = list(datasets_module.registered().values())
    lines = ["| dataset | scene prior of the `warp` synthesizer | what the images show |", "|---|---|---|"]
    lines += [f"| {s.title} | {s.scene.describe()} | {s.scene.note} |" for s in specs]
    lines += ["", "| dataset | ground truth | source |", "|---|---|---|"]
    lines += [f"| {s.title} | {s.ground_truth_rule} | {s.url} |" for s in specs]
    lines += ["", "| descriptor | group | tags | weights | what it is |", "|---|---|---|---|---|"]
    for name in descriptors_module.available():
        d = descriptors_module.get(name)
        tags = ", ".join(t for t in type(d).all_tags() if t not in ("learned", "weight-free"))
        weights = "published weights" if d.weights else "none"
        lines.append(f"| `{name}` | {group_of(name) or '-'} | {tags or '-'} | {weights} | {d.summary}"
                     + (f" (plugin {d.plugin})" if d.plugin else "") + " |")
    return "\n".join(lines) + "\n"


def write_registry_tables(out: Path) -> None:
    """``book/results/registry.md``, included by the first page (:func:`registry_tables`)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(registry_tables())


def write_town_strip(out: Path, places=(0, 40, 80, 120, 160, 199)) -> None:
    """``book/results/town.png``, shown on the first page: the rendered town's reference (top) and query (bottom)
    images at six places, side by side (the registered dataset's own files)."""
    import numpy as np
    from PIL import Image

    town = datasets_module.load("rendered")
    columns = [np.concatenate([np.asarray(Image.open(town.reference_paths[i])), np.asarray(Image.open(town.query_paths[i]))])
               for i in places if i < town.n_reference]
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.concatenate(columns, axis=1)).save(out)
