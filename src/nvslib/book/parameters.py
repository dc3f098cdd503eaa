"""A chapter's parameters: the defaults of its notebook's ``parameters`` cell, overrides given on the command line
(``python -m nvslib.book --param NAME=VALUE``, papermill's ``-p`` semantics with the value read as YAML) checked
against them before any work, and, inside a chapter's kernel, papermill's ``-p`` strings read back as lists."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import yaml

from ..errors import ConfigError


def notebook_parameters(notebook: Path) -> dict:
    """The names and default values of ``notebook``'s cell tagged ``parameters`` (literals; anything else ``None``)."""
    nb = json.loads(Path(notebook).read_text())
    cell = next((c for c in nb["cells"] if "parameters" in c.get("metadata", {}).get("tags", [])), None)
    if cell is None:
        raise ConfigError(f"{notebook} has no cell tagged 'parameters'")
    out = {}
    for node in ast.parse("".join(cell["source"])).body:
        if isinstance(node, ast.Assign):
            try:
                value = ast.literal_eval(node.value)
            except ValueError:
                value = None
            out.update({t.id: value for t in node.targets if isinstance(t, ast.Name)})
    return out


def parse_overrides(pairs) -> dict:
    """``["ks=[10, 50]", "levels=[large]"]`` -> ``{"ks": [10, 50], "levels": ["large"]}`` (each value read as YAML)."""
    out = {}
    for pair in pairs or []:
        name, sep, value = pair.partition("=")
        if not sep or not name.strip():
            raise ConfigError(f"--param takes NAME=VALUE (the value read as YAML, e.g. ks='[10, 50]'), got {pair!r}")
        try:
            out[name.strip()] = yaml.safe_load(value)
        except yaml.YAMLError as exc:
            raise ConfigError(f"--param {name}: {value!r} is not YAML ({str(exc).splitlines()[0]})") from None
    return out


def _kind(value) -> str:
    return {bool: "true/false", int: "a number", float: "a number", str: "a string", list: "a list", dict: "a mapping"}.get(
        type(value), type(value).__name__)


def _fits(value, default) -> bool:
    if default is None:
        return True
    if isinstance(default, bool) or isinstance(value, bool):
        return isinstance(value, bool) and isinstance(default, bool)
    if isinstance(default, (int, float)):
        return isinstance(value, (int, float))
    return isinstance(value, type(default))


def check_overrides(chapters: list[dict], overrides: dict, root: Path) -> None:
    """Every override is a parameter of every chapter it is applied to, of the kind its default is: one clear
    error (naming the chapter, the parameter and the expected kind) before any work."""
    for chapter in chapters:
        defaults = notebook_parameters(root / chapter["notebook"])
        for name, value in overrides.items():
            if name not in defaults:
                raise ConfigError(f"--param {name}: chapter {chapter['name']!r} ({chapter['notebook']}) has no parameter "
                                  f"{name!r}; its parameters: {', '.join(defaults)}")
            if not _fits(value, defaults[name]):
                raise ConfigError(f"--param {name}={value!r}: chapter {chapter['name']!r} takes {_kind(defaults[name])} "
                                  f"(its default: {defaults[name]!r})")


def read_back(value):
    """papermill's ``-p NAME '[10, 50]'`` passes the string; a string shaped like a YAML list or mapping (starting
    with ``[`` or ``{``) is read back as one. Other values are returned unchanged."""
    if isinstance(value, str) and value.strip()[:1] in ("[", "{"):
        try:
            parsed = yaml.safe_load(value)
        except yaml.YAMLError:
            return value
        return parsed if isinstance(parsed, (list, dict)) else value
    return value


def read_back_namespace(namespace: dict) -> None:
    """:func:`read_back` every public value of a chapter kernel's namespace (its parameters, as papermill set them)."""
    for name, value in list(namespace.items()):
        if not name.startswith("_") and isinstance(value, str):
            namespace[name] = read_back(value)


def with_overrides(chapters: list[dict], overrides: dict, root: Path) -> list[dict]:
    """The chapters with ``overrides`` checked (:func:`check_overrides`) and set in their parameters; each chapter
    records them (``overrides``) for its provenance box, and its fingerprint holds them (a later build with the
    book's own parameters runs it again)."""
    if not overrides:
        return chapters
    check_overrides(chapters, overrides, root)
    return [{**c, "parameters": {**c.get("parameters", {}), **overrides}, "overrides": dict(overrides)} for c in chapters]
