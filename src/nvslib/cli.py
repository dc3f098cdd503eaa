"""The ``nvslib`` command line.

``nvslib datasets`` (``--check FOLDER``), ``nvslib descriptors``, ``nvslib evaluate``, ``nvslib grid`` and
``nvslib synthesize``. A dataset is a registered name or a dataset folder (:mod:`nvslib.datasets.folders`);
descriptors, datasets and synthesizers of installed plugins are there too (:mod:`nvslib.plugins`). Every name
and value is checked before any work; user errors print one line to stderr and exit with 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path

import pandas as pd

from .errors import ConfigError, DatasetError, NvslibError

COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {}


def command(func: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    COMMANDS[func.__name__.removeprefix("cmd_")] = func
    return func


@command
def cmd_datasets(args: argparse.Namespace) -> int:
    from . import datasets

    if args.check:
        report = datasets.inspect(datasets.load(args.check, root=args.root, **_options(args.dataset_option, "--dataset-option")))
        problems = report.pop("problems")
        for key, value in report.items():
            print(f"{key}: {value}")
        print("problems: " + ("none" if not problems else f"{len(problems)}"))
        for problem in problems:
            print(f"  - {problem}")
        return 0
    for name in args.download or []:
        folder = datasets.download(name, root=args.root)
        print(f"downloaded {name} into {folder} (checked: {datasets.spec(name).source.checks})")
    rows = [
        {"name": s.name, "title": s.title, "present": s.is_present(args.root), "path": "" if s.factory else str(s.path(args.root)),
         "plugin": s.plugin}
        for s in datasets.registered().values()
    ]
    print(pd.DataFrame(rows).to_string(index=False))
    return 0


@command
def cmd_descriptors(args: argparse.Namespace) -> int:
    from . import descriptors

    rows = []
    for name in descriptors.available():
        d = descriptors.get(name)
        rows.append({
            "name": name,
            "weights": "none needed" if not d.weights else ("present" if d.weights_present() else "missing"),
            "tags": ", ".join(t for t in type(d).all_tags() if t not in ("learned", "weight-free")),
            "plugin": d.plugin or "built-in",
            "summary": d.summary,
        })
    with pd.option_context("display.max_colwidth", 90):
        print(pd.DataFrame(rows).to_string(index=False))
    return 0


@command
def cmd_evaluate(args: argparse.Namespace) -> int:
    from . import datasets, descriptors, experiment

    # every name and option is checked before anything is loaded or downloaded
    descriptor = descriptors.get(args.descriptor, **_options(args.descriptor_option))
    datasets.key_of(args.dataset)
    dataset = datasets.load(args.dataset, root=args.root, download=not args.no_download, **_options(args.dataset_option, "--dataset-option"))
    result = experiment.evaluate(dataset, descriptor, use_cache=not args.no_cache, progress=_progress(args))
    if args.json:
        print(json.dumps(result))
    else:
        table = pd.DataFrame([result]).drop(columns=["seconds"])
        print(table.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
        print(f"({result['seconds']:.2f} s)")
    return 0


@command
def cmd_grid(args: argparse.Namespace) -> int:
    from . import datasets, descriptors, experiment, stats, synthesis

    # every name and value is checked before any image is read
    spec = experiment.GridSpec(targets=args.target, ks=args.k, levels=args.level, seeds=args.seed, preset=args.preset)
    used = [descriptors.get(name) for name in args.descriptor]
    synth = synthesis.get(args.synthesizer, **_options(args.synthesizer_option, "--synthesizer-option"))
    [datasets.key_of(name) for name in args.dataset]
    if args.out and Path(args.out).suffix.lower() not in (".csv", ".parquet"):
        raise ConfigError(f"--out {args.out}: the table is written as CSV (.csv) or Parquet (.parquet)")
    loaded = [datasets.load(name, root=args.root, download=not args.no_download, **_options(args.dataset_option, "--dataset-option"))
              for name in args.dataset]
    grid = experiment.run_grid(loaded, used, synth, spec, n_jobs=args.n_jobs, progress=_progress(args))
    table = stats.summarize(grid, "delta_auc", ["dataset", "descriptor", "target", "level", "k"])
    with pd.option_context("display.width", 160):
        print(f"AUC change against the base case, mean and 95% bootstrap interval over {len(spec.seeds)} seed(s):")
        print(table.to_string(index=False, float_format=lambda v: f"{v:+.4f}"))
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        grid.to_parquet(out, index=False) if out.suffix.lower() == ".parquet" else grid.to_csv(out, index=False)
        print(f"wrote {len(grid)} rows to {out}")
    return 0


@command
def cmd_synthesize(args: argparse.Namespace) -> int:
    from . import synthesis
    from .datasets import load_image, spec

    if not Path(args.image).is_file():
        raise DatasetError(f"image file not found: {args.image}")
    image = load_image(args.image, hint="Give a JPEG, PNG or other image file Pillow reads.")
    options = {"depth": args.depth, "fovy_deg": args.fovy, "frame": args.frame}
    if args.depth_model:
        options["depth_options"] = {"model": args.depth_model}
    if args.scene:  # a registry dataset's depth prior, without loading its images
        scene = spec(args.scene).scene
        options["depth"] = scene.depth if args.depth in (None, "scene") else args.depth
        options["depth_options"] = dict(scene.depth_options) if options["depth"] == scene.depth else options.get("depth_options", {})
    accepted = synthesis.SYNTHESIZERS.classes.get(args.synthesizer, synthesis.Synthesizer).defaults
    synth = synthesis.get(args.synthesizer, **{k: v for k, v in options.items() if k in accepted and v is not None})
    viewpoint = synthesis.Viewpoint(args.azimuth, args.elevation, args.radius)
    view = synth.synthesize(image, viewpoint, seed=args.seed)
    synthesis.save_view(view, args.output)
    print(f"wrote {args.output} ({view.mask.mean():.1%} of pixels warped from the source)")
    return 0


OPTION_EXAMPLES = {"--descriptor-option": "backbone=resnet50", "--synthesizer-option": "depth=zoedepth",
                   "--dataset-option": "positive_dist_threshold=10"}


def _options(pairs: list[str] | None, flag: str = "--descriptor-option") -> dict:
    """``["backbone=resnet50", "batch_size=4"]`` -> ``{"backbone": "resnet50", "batch_size": 4}`` (Python literals
    where a value reads as one, otherwise the string); ``flag`` names the option in the error."""
    import ast

    options = {}
    for pair in pairs or []:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise ConfigError(f"{flag} takes KEY=VALUE, got {pair!r} (e.g. {flag} {OPTION_EXAMPLES[flag]})")
        try:
            options[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            options[key] = value
    return options


def _progress(args: argparse.Namespace) -> bool:
    """Progress bars only on a terminal, and never with --json: errors stay one line on stderr."""
    return not getattr(args, "json", False) and sys.stderr.isatty()


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(prog="nvslib", description="Novel view synthesis for visual place recognition")
    parser.add_argument("--version", action="version", version=f"nvslib {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("datasets", help="list the datasets and whether each is present; --check a dataset or folder")
    p.add_argument("--root", help="data root (default: $NVSLIB_DATA)")
    p.add_argument("--download", nargs="+", metavar="NAME",
                   help="download these datasets into the data root (checked), even where a bundled copy exists")
    p.add_argument("--check", metavar="NAME_OR_FOLDER",
                   help="load a dataset (a name or a folder) and print what it holds: counts, image sizes, ground truth, problems")
    p.add_argument("--dataset-option", action="append", metavar="KEY=VALUE",
                   help="a folder dataset's option, e.g. positive_dist_threshold=10")
    sub.add_parser("descriptors", help="list the descriptors and whether their weights are present")
    p = sub.add_parser("evaluate", help="AUC, recall@K and R@100P of one descriptor on one dataset")
    p.add_argument("--dataset", required=True, help="a registered name or a dataset folder")
    p.add_argument("--dataset-option", action="append", metavar="KEY=VALUE",
                   help="a folder dataset's option, e.g. positive_dist_threshold=10")
    p.add_argument("--descriptor", required=True)
    p.add_argument("--descriptor-option", action="append", metavar="KEY=VALUE",
                   help="a descriptor option, repeatable (e.g. --descriptor-option backbone=resnet50; `nvslib descriptors` "
                        "lists them)")
    p.add_argument("--option", action="append", dest="descriptor_option", help=argparse.SUPPRESS)  # nvslib 0.2's spelling
    p.add_argument("--root", help="data root (default: $NVSLIB_DATA)")
    p.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    p.add_argument("--no-cache", action="store_true", help="neither read nor write the descriptor cache")
    p.add_argument("--no-download", action="store_true", help="fail instead of downloading a missing dataset")
    p = sub.add_parser("grid", help="the injection grid: AUC change per dataset, descriptor, target, level and k")
    p.add_argument("--dataset", action="append", required=True, help="a registered name or a dataset folder (repeatable)")
    p.add_argument("--descriptor", action="append", required=True, help="repeatable")
    p.add_argument("--synthesizer", default="warp")
    p.add_argument("--synthesizer-option", action="append", metavar="KEY=VALUE",
                   help="a synthesizer option, repeatable (e.g. --synthesizer-option depth=zoedepth)")
    p.add_argument("--target", nargs="+", default=["query"], help="query and/or reference")
    p.add_argument("--k", nargs="+", type=int, default=[10, 50, 100], help="views injected")
    p.add_argument("--level", nargs="+", default=["small", "medium", "large"], help="viewpoint levels")
    p.add_argument("--seed", nargs="+", type=int, default=[0])
    p.add_argument("--preset", default="paper", help="how viewpoints are drawn (nvslib.synthesis.PRESETS)")
    p.add_argument("--n-jobs", type=int, default=1, help="cells in parallel (joblib)")
    p.add_argument("--out", help="write every row as CSV (.csv) or Parquet (.parquet)")
    p.add_argument("--root", help="data root (default: $NVSLIB_DATA)")
    p.add_argument("--dataset-option", action="append", metavar="KEY=VALUE")
    p.add_argument("--no-download", action="store_true", help="fail instead of downloading a missing dataset")
    p = sub.add_parser("synthesize", help="render a novel view of one image")
    p.add_argument("image")
    p.add_argument("--azimuth", type=float, default=0.0, help="degrees, positive = camera moves right")
    p.add_argument("--elevation", type=float, default=0.0, help="degrees, positive = camera rises, looks down")
    p.add_argument("--radius", type=float, default=0.0, help="offset from the pivot distance, depth units")
    from .synthesis.depth import DEPTH_SOURCES

    p.add_argument("--depth", default=None, choices=["scene", *DEPTH_SOURCES],
                   help="depth source of the warp synthesizer (default: scene, the --scene dataset's prior)")
    p.add_argument("--depth-model", help="a learned depth source's model: a Hugging Face id or a local folder "
                                         "(save_pretrained), e.g. for offline machines")
    p.add_argument("--scene", help="use this registry dataset's scene prior (e.g. corridor: a 2 m wide box)")
    p.add_argument("--frame", choices=["none", "detect"], default=None, help="detect and keep a camera frame (vignette)")
    p.add_argument("--seed", type=int, default=0, help="seed of a stochastic synthesizer (genwarp)")
    p.add_argument("--fovy", type=float, default=None, help="vertical field of view in degrees")
    p.add_argument("--synthesizer", default="warp")
    p.add_argument("-o", "--output", required=True, help="output image; the suffix picks the format (.png, .jpg, ...)")
    return parser


def main(argv: list[str] | None = None) -> int:
    from .errors import one_line_warnings

    one_line_warnings()
    args = build_parser().parse_args(argv)
    from .stopping import Stopped, end_after_stop, stop_on_signals

    try:
        with stop_on_signals():
            return COMMANDS[args.command](args)
    except Stopped as stop:  # Ctrl-C, SIGTERM, SIGHUP: the worker pools ended, what finished kept
        end_after_stop()
        print(f"nvslib: stopped by {stop.name}; what finished is in the cache: the same command resumes from there",
              file=sys.stderr)
        return stop.exit_status
    except NvslibError as exc:
        print(f"nvslib: error: {exc}", file=sys.stderr)
        return 2
    except ImportError as exc:  # an optional dependency (Parquet: pyarrow)
        print(f"nvslib: error: {exc} (pip install the package it names)", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
