"""Every code block of the README and of the book's guide (``book/guide/*.md``) runs as written.

Python blocks run in this process, page by page in one namespace. Shell lines run verbatim with bash in a scratch
folder laid out as a checkout is (the book's sources copied, ``src/`` and the example plugin beside them, and a
``.venv`` of its own that sees the checkout's packages, so ``pip install`` there leaves the checkout's environment
alone), with ``HOME`` a scratch folder holding the data page's ``~/my-campus`` (its ``nvslib.yml`` is the page's
YAML block). The rerun commands run in their own test below; the cluster page's commands in
``tests/test_cluster.py``, read from the same page. The few lines no test runs are listed in ``NOT_RUN`` with the
reason, and a test holds that each is still on its page."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import sysconfig
import textwrap
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, copy_book_sources, write_images

GUIDE = REPO / "book" / "guide"
PAGES = [REPO / "README.md", *sorted(GUIDE.glob("*.md"))]
LANGUAGES = {"python", "bash", "yaml"}

# The shell lines of the docs that no test runs as written, and why.
NOT_RUN = {
    "make book": "the whole book (about 16 minutes): .ci/run's clean-clone check builds it; "
                 "tests/test_your_data_in_the_book.py builds every chapter, cut",
    "make test": "the test suite itself, which .ci/run runs",
    'make book BOOK_ARGS="--descriptor mine --dataset ~/data/pitts30k_test"':
        "placeholders for your descriptor and folder: tests/test_your_data_in_the_book.py builds the book with a "
        "real folder and plugin",
    "git clone https://github.com/sony/genwarp && cd genwarp && bash scripts/download_models.sh ./checkpoints":
        "GenWarp's set-up needs GitHub, its checkpoints and a CUDA GPU; tests/test_learned_depth.py holds the steps "
        "equal to genwarp.SETUP_STEPS",
    "git clone https://github.com/isl-org/ZoeDepth.git extern/ZoeDepth": "GenWarp's set-up (network)",
    '../nvslib/.venv/bin/pip install diffusers accelerate transformers scipy omegaconf einops roma jaxtyping '
    '"git+https://github.com/pesser/splatting" "timm==0.6.7"':
        "GenWarp's set-up (network, GitHub)",
    "export NVSLIB_GENWARP=$PWD": "GenWarp's set-up",
    'make book BOOK_ARGS="--scheduler tcp://host:8786"':
        "the whole book on a cluster: tests/test_cluster.py runs the page's first try and plan lines",
}


def code_blocks(page: Path) -> list[tuple[str, str]]:
    """``(language, text)`` of every fenced block of a page, in order (a block indented in a list, dedented)."""
    return [(lang, textwrap.dedent(text))
            for lang, text in re.findall(r"^[ \t]*```(\w+)\n(.*?)^[ \t]*```", page.read_text(), flags=re.S | re.M)]


def shell_lines(block: str) -> list[str]:
    """A shell block's commands: continuations joined, comments dropped, runs of spaces made one (outside quotes,
    which these commands hold no runs of spaces in)."""
    lines = (re.sub(r"\s+#\s.*$", "", line).strip() for line in block.replace("\\\n", " ").splitlines())
    return [re.sub(r"\s+", " ", line) for line in lines if line and not line.startswith("#")]


def rerun_commands() -> list[str]:
    """The rerun page's "With your own parameters" commands and the README's rerun line, as written."""
    text = (GUIDE / "rerun.md").read_text()
    section = text[text.index("## With your own parameters"):].split("\n## ", 1)[0]
    commands = [line for block in re.findall(r"```bash\n(.*?)```", section, re.S) for line in shell_lines(block)]
    readme = [line for lang, block in code_blocks(REPO / "README.md") if lang == "bash" for line in shell_lines(block)]
    return commands + [line for line in readme if "--only grid" in line]


def cluster_lines() -> list[str]:
    return [line for lang, block in code_blocks(GUIDE / "cluster.md") if lang == "bash" for line in shell_lines(block)]


def lines_run_here() -> list[str]:
    elsewhere = set(rerun_commands()) | set(cluster_lines()) | set(NOT_RUN)
    return [line for page in PAGES for lang, block in code_blocks(page) if lang == "bash"
            for line in shell_lines(block) if line not in elsewhere]


def test_the_docs_hold_only_runnable_languages_and_every_unrun_line_is_still_there():
    langs = {lang for page in PAGES for lang, _ in code_blocks(page)}
    assert langs <= LANGUAGES, langs
    every = {line for page in PAGES for lang, block in code_blocks(page) if lang == "bash" for line in shell_lines(block)}
    assert set(NOT_RUN) <= every, set(NOT_RUN) - every
    assert len(PAGES) == 11  # the README and the guide's ten pages


@pytest.fixture
def registry_restored(monkeypatch):
    from nvslib.descriptors.base import DESCRIPTORS

    monkeypatch.setattr(DESCRIPTORS, "_classes", dict(DESCRIPTORS.classes))  # the library page registers one


@pytest.mark.parametrize("page", [p for p in PAGES if any(lang == "python" for lang, _ in code_blocks(p))],
                         ids=lambda p: p.stem)
def test_the_python_blocks_run_as_written(page, town, registry_restored, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for i, (lang, block) in enumerate(code_blocks(page)):
        if lang == "python":
            exec(compile(block, f"{page.name} block {i}", "exec"), namespace)
    printed = capsys.readouterr().out
    assert printed.strip(), f"{page.name}'s examples print nothing"
    if page.stem == "library":  # the own-descriptor example's grid: both descriptors, every cell, finite
        grid = namespace["grid"]
        assert set(grid.descriptor) == {"tiny-grey", "sad"} and set(grid.k) == {10, 50} and set(grid.seed) == {0, 1, 2}
        assert np.isfinite(grid.auc).all() and "tiny-grey" in printed


def scratch_checkout(tmp_path: Path) -> Path:
    """A folder laid out as a checkout, with a ``.venv`` of its own (no pip of its own: the checkout's packages,
    nvslib's editable install among them, are on its path; ``pip`` and ``nvslib`` are the console scripts pip
    writes)."""
    scratch = copy_book_sources(tmp_path / "checkout")
    shutil.copytree(REPO / "examples", scratch / "examples", ignore=shutil.ignore_patterns("build", "*.egg-info"))
    (scratch / "src").symlink_to(REPO / "src", target_is_directory=True)
    venv = scratch / ".venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    purelib = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                             capture_output=True, text=True, check=True).stdout.strip()
    checkout_site = sysconfig.get_paths()["purelib"]  # this interpreter's: the checkout's .venv
    Path(purelib, "checkout-packages.pth").write_text(f"import site; site.addsitedir({checkout_site!r})\n")
    for script, module in (("pip", "pip._internal.cli.main"), ("nvslib", "nvslib.cli")):
        path = venv / "bin" / script
        path.write_text(f"#!{python}\nimport sys\nfrom {module} import main\nsys.exit(main())\n")
        path.chmod(0o755)
    return scratch


def my_campus(home: Path) -> Path:
    """The data page's ``~/my-campus``: day/ and night/ images and the page's ``nvslib.yml``, as written."""
    (yml,) = [block for lang, block in code_blocks(GUIDE / "data.md") if lang == "yaml"]
    folder = home / "my-campus"
    names = [f"{i:04d}.png" for i in range(12)]
    write_images(folder / "day", names, seed=0)
    write_images(folder / "night", names, seed=0)  # the same places: frame-for-frame ground truth
    (folder / "nvslib.yml").write_text(yml)
    return folder


def test_the_shell_lines_run_as_written(tmp_path, town):
    from nvslib.paths import cache_dir

    before = sorted((REPO / "examples").rglob("*"))
    scratch = scratch_checkout(tmp_path)
    home = tmp_path / "home"
    my_campus(home)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NVSLIB_BOOK", "NVSLIB_SCHEDULER", "VIRTUAL_ENV"))}
    env |= {"HOME": str(home), "NVSLIB_BOOK_ROOT": str(scratch), "NVSLIB_DATA": str(tmp_path / "empty"),
            "NVSLIB_CACHE": str(cache_dir()), "NVSLIB_OFFLINE": "1", "MPLBACKEND": "Agg",
            "PIP_NO_INDEX": "1", "PIP_NO_BUILD_ISOLATION": "0"}  # offline: pip builds the plugin with what is installed
    lines = lines_run_here()
    assert len(lines) >= 15 and any("--check ~/my-campus" in line for line in lines)
    outputs = {}
    for line in dict.fromkeys(lines):
        out = subprocess.run(line, shell=True, executable="/bin/bash", cwd=scratch, env=env, capture_output=True,
                             text=True, timeout=900)
        assert out.returncode == 0, (line, out.stdout[-2000:], out.stderr[-2000:])
        outputs[line] = out.stdout
    assert any("my-campus" in text and "12" in text for line, text in outputs.items() if "--check" in line), outputs
    assert any("gradient-thumbnail" in text for line, text in outputs.items() if "gradient-thumbnail" in line)
    assert (scratch / "view.png").is_file() and (scratch / "grid.csv").is_file()
    assert sorted((REPO / "examples").rglob("*")) == before  # the plugin was built in the scratch copy


def test_the_documented_rerun_commands_run_verbatim(tmp_path, town):
    """Every rerun command of the rerun page and the README, verbatim, in a scratch copy of the book's sources (the
    checkout's .venv linked in; the book build pointed at the copy; the session's rendered town in the cache they
    share): each succeeds, and the book's --param runs rebuild the grid page with the new value and name it in the
    provenance box."""
    commands = rerun_commands()
    assert len(commands) == 4 and sum("--param" in c for c in commands) == 2
    scratch = copy_book_sources(tmp_path / "scratch", "Makefile", "pyproject.toml", "constraints.txt")
    (scratch / ".venv").symlink_to(REPO / ".venv")
    env = {**os.environ, "NVSLIB_BOOK_ROOT": str(scratch), "NVSLIB_DATA": str(tmp_path / "empty"), "NVSLIB_OFFLINE": "1",
           "MPLBACKEND": "Agg"}
    for command in commands:
        out = subprocess.run(command, shell=True, cwd=scratch, env=env, capture_output=True, text=True, timeout=1200)
        assert out.returncode == 0, (command, out.stdout[-2000:], out.stderr[-2000:])
    page = (scratch / "book" / "results" / "04_grid.ipynb").read_text()
    assert "Parameters overridden for this build" in page and "ks = [10, 50]" in page
    assert (scratch / "_build" / "html" / "book" / "results" / "04_grid.html").is_file()  # the README's line builds HTML
