"""The package's shape: no import cycle, no class defined inside a function, networks that pickle,
notebooks that illustrate (no function definitions in their code cells)."""

from __future__ import annotations

import ast
import json
import pickle
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "nvslib"
NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path) -> set[str]:
    """Every nvslib module ``path`` imports, at module level or inside functions."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("nvslib")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.startswith("nvslib"):
                if node.module:  # "from .x import y": x, and y when y is a module of x
                    found.add(target)
                found |= {f"{target}.{a.name}" for a in node.names}  # "from . import x": the module x only
    return found


def graph() -> dict[str, set[str]]:
    modules = {module_name(p): p for p in PACKAGE.rglob("*.py")}
    return {name: {t for t in imports_of(path) if t in modules and t != name} for name, path in modules.items()}


def test_no_import_cycle():
    """A depth-first walk of the import graph (function-level imports included) meets no module twice on
    one path. A package's ``__init__`` importing its own modules is not a cycle: the modules must not
    import the package back, which the walk catches like any other edge."""
    edges = graph()
    cycles = []

    def walk(node, path, on_path, done):
        on_path.add(node)
        for nxt in sorted(edges[node]):
            if nxt in on_path:
                cycles.append(path[path.index(nxt):] + [nxt])
            elif nxt not in done:
                walk(nxt, path + [nxt], on_path, done)
        on_path.discard(node)
        done.add(node)

    done: set[str] = set()
    for start in sorted(edges):
        if start not in done:
            walk(start, [start], set(), done)
    # a package importing its submodules (for registration) is fine; a submodule importing its package back is not
    real = [c for c in cycles if not all(b.startswith(a + ".") or a == b for a, b in zip(c, c[1:]))]
    assert not real, "\n".join(" -> ".join(c) for c in real)


def test_no_class_is_defined_inside_a_function():
    offenders = []
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                offenders += [f"{path.relative_to(PACKAGE)}:{inner.lineno} {inner.name} in {node.name}"
                              for inner in ast.walk(node) if isinstance(inner, ast.ClassDef)]
    assert not offenders, offenders


def test_notebook_code_cells_define_no_functions():
    """Notebooks illustrate; the library computes."""
    offenders = []
    for path in sorted(NOTEBOOKS.glob("*.ipynb")):
        for i, cell in enumerate(json.loads(path.read_text())["cells"]):
            if cell["cell_type"] == "code" and any(line.lstrip().startswith(("def ", "class ")) for line in cell["source"]):
                offenders.append(f"{path.name} cell {i}")
    assert not offenders, offenders


def test_every_built_network_pickles():
    """The networks of every learned descriptor (module-level classes), built at small shapes, survive
    pickling and give the same output afterwards."""
    torch = pytest.importorskip("torch")
    from test_modern import tiny_state

    from nvslib import descriptors
    from nvslib.descriptors.nets.geolocalization import GeoLocalizationNet
    from nvslib.descriptors.nets.patchnetvlad import PatchNetVLADNet

    nets = {"cosplace": GeoLocalizationNet(64), "patchnetvlad": PatchNetVLADNet(16, 4),
            "megaloc": descriptors.get("megaloc").network(tiny_state("megaloc")),
            "salad": descriptors.get("salad").network(tiny_state("salad")),
            "boq-dinov2": descriptors.get("boq").network(tiny_state("boq-dinov2")),
            "boq-resnet50": descriptors.get("boq", backbone="resnet50").network(tiny_state("boq-resnet50"))}
    x = torch.rand(1, 3, 56, 56)
    for name, net in nets.items():
        net.eval()
        copy = pickle.loads(pickle.dumps(net))
        with torch.inference_mode():
            if name == "patchnetvlad":
                torch.testing.assert_close(copy.pool(copy.encoder(x)), net.pool(net.encoder(x)), rtol=0, atol=0)
            else:
                torch.testing.assert_close(copy(x), net(x), rtol=0, atol=0)


def test_every_method_file_names_its_paper_and_the_upstream_commit_it_was_checked_against():
    """Each descriptor's file opens with its paper (or origin) and the upstream commit it was read at (40 hex
    digits), or says that no upstream code is followed."""
    import re
    import sys

    from nvslib import descriptors

    files = {Path(sys.modules[cls.__module__].__file__) for cls in descriptors.DESCRIPTORS.classes.values()
             if cls.__module__.startswith("nvslib.")}
    assert len(files) >= 12
    for file in sorted(files):
        doc = ast.get_docstring(ast.parse(file.read_text())) or ""
        assert re.search(r"Paper|Papers|Origin|\(\w[^()]*\d{4}\)", doc), f"{file.name}: no paper"
        assert re.search(r"\b[0-9a-f]{40}\b", doc) or "No upstream code is followed" in doc, f"{file.name}: no upstream commit"


def test_the_chapter_api_never_imports_the_build_driver():
    """A chapter's kernel imports ``nvslib.book`` (the chapter API): nothing it reaches, at module level or
    inside functions, is the build driver."""
    edges = graph()
    seen, todo = set(), ["nvslib.book.chapter", "nvslib.book"]
    while todo:
        node = todo.pop()
        if node not in seen:
            seen.add(node)
            todo += list(edges.get(node, ()))
    assert "nvslib.book.build" not in seen, sorted(seen)


def test_no_module_is_over_450_lines():
    """A module that grows past 450 lines does several jobs: split it by job."""
    long = {str(p.relative_to(PACKAGE)): n for p in PACKAGE.rglob("*.py") if (n := len(p.read_text().splitlines())) > 450}
    assert not long, long
