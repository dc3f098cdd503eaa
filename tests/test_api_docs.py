"""The API reference: a page per public module in the book, each in the table of contents, and a docstring on every
public name (a module's ``__all__``, else the functions and classes it defines), on the public methods of its
public classes (an override inherits its base's, as Sphinx shows it), and on the module itself."""

from __future__ import annotations

import importlib
import inspect
import re

import pytest
import yaml
from conftest import REPO

PUBLIC_MODULES = ("datasets", "descriptors", "synthesis", "experiment", "metrics", "augment", "aerial", "studies", "work", "tables",
                  "figures", "diagnostics", "stats", "cluster", "plugins", "registry", "street")


def public_names(module) -> list[str]:
    if hasattr(module, "__all__"):
        return list(module.__all__)
    return [name for name, obj in vars(module).items() if not name.startswith("_")
            and (inspect.isfunction(obj) or inspect.isclass(obj)) and obj.__module__ == module.__name__]


def undocumented(module) -> list[str]:
    missing = [] if module.__doc__ else [module.__name__]
    for name in public_names(module):
        obj = getattr(module, name)
        if callable(obj) and not (obj.__doc__ or "").strip():
            missing.append(f"{module.__name__}.{name}")
        if inspect.isclass(obj) and obj.__module__.startswith("nvslib"):
            for attr, member in vars(obj).items():  # its own methods; an override inherits its base's docstring
                member = member.__func__ if isinstance(member, (classmethod, staticmethod)) else member
                if not attr.startswith("_") and (inspect.isfunction(member) or isinstance(member, property)) \
                        and not inspect.getdoc(getattr(obj, attr)):
                    missing.append(f"{module.__name__}.{name}.{attr}")
    return missing


@pytest.mark.parametrize("name", PUBLIC_MODULES)
def test_every_public_name_has_a_docstring(name):
    assert undocumented(importlib.import_module(f"nvslib.{name}")) == []


def test_the_docstring_check_finds_a_missing_docstring():
    import types

    module = types.ModuleType("nvslib.fake", "A module.")

    def documented():
        """Yes."""

    def bare():
        pass

    class Thing:
        """A thing."""

        def method(self):
            pass

    for obj in (documented, bare, Thing):
        obj.__module__ = module.__name__
        setattr(module, obj.__name__, obj)
    assert undocumented(module) == ["nvslib.fake.bare", "nvslib.fake.Thing.method"]


def test_a_reference_page_per_public_module_in_the_table_of_contents():
    toc = yaml.safe_load((REPO / "_toc.yml").read_text())
    files = re.findall(r"file: (\S+)", (REPO / "_toc.yml").read_text())
    assert toc and "book/api/index" in files
    for name in PUBLIC_MODULES:
        page = REPO / "book" / "api" / f"{name}.md"
        text = page.read_text()
        assert f".. automodule:: nvslib.{name}" in text and ":members:" in text, page
        assert f"book/api/{name}" in files
        module = importlib.import_module(f"nvslib.{name}")
        assert (":imported-members:" in text) == hasattr(module, "__all__"), page  # a package documents its __all__
    assert sorted(p.stem for p in (REPO / "book" / "api").glob("*.md")) == sorted([*PUBLIC_MODULES, "index"])
