"""What a build needs before its chapters run: each missing dataset and checkpoint fetched once, the plan of what
the chapters will compute (and the profile that fits the budget), and the summary the first page includes."""

from __future__ import annotations

import json
from pathlib import Path

from .. import datasets as datasets_module
from .. import descriptors as descriptors_module
from ..errors import NvslibError
from .chapter import load_datasets, load_descriptors
from .profiles import PROFILE_ORDER, PROFILES, chapters_of, inputs_of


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


def plan_lines(chapters: list[dict]):
    """The cost plan's lines (:func:`nvslib.plan.build_plan`) of ``chapters``, calibrating descriptors as needed;
    nothing is downloaded (the rendered street is made, once, as the build would)."""
    from .. import plan

    names, used = inputs_of(chapters)
    generated = [n for n, s in datasets_module.registered().items() if s.generated]  # rendered here, not downloaded
    loaded, _ = load_datasets([n for n in names if n not in generated], download=False)
    if set(names) & set(generated) or any("query_offsets" in c.get("parameters", {}) for c in chapters):  # the street part
        loaded += load_datasets(generated)[0]
    usable, _ = load_descriptors(used)
    return plan.build_plan(chapters, {d.name: d for d in loaded}, {d.name: d for d in usable})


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
    minutes, and every profile's estimate; ``quick`` when none fits."""
    from .. import plan

    estimates = {}
    for profile in PROFILE_ORDER:
        lines = plan_lines(chapters_of(spec, only, profile, descriptors, datasets))
        estimates[profile] = plan.wall_minutes(lines, jobs)
        if estimates[profile] <= budget_min:
            return profile, estimates
    return PROFILE_ORDER[-1], estimates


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
    rows += [f"| {Path(n).name} | your folder `{n}`, not in the paper |" for n in sorted(names) if datasets_module.is_folder(n)]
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
