"""A Sphinx extension of the book's own: each page's scripts once.

sphinx-thebe adds its inline configuration script (``const THEBE_JS_URL = ...``) each time the build reads the
documents, and Jupyter Book's build reads them twice, so every page declared the constant twice and the browser
stopped the second script with an uncaught ``SyntaxError`` (``tests/test_browser.py`` found it). Sphinx drops a
second script of the same file name, but the two inline copies differ in theirs (``None`` and ``""``); this drops
a script whose file name, priority and attributes (its body) are a kept one's.
"""

from __future__ import annotations


def unique_scripts(app, pagename, templatename, context, doctree) -> None:
    """Keep the first of each (file name, priority, attributes) script of a page, in order; an inline script's
    file name (``None`` or ``""``) counts as empty."""
    seen, kept = set(), []
    for script in context.get("script_files", []):
        key = (getattr(script, "filename", script) or "", getattr(script, "priority", 0),
               repr(sorted(getattr(script, "attributes", {}).items())))
        if key not in seen:
            seen.add(key)
            kept.append(script)
    context["script_files"] = kept


def setup(app):
    app.connect("html-page-context", unique_scripts)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
