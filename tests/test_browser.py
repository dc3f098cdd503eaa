"""The built book in a real browser: every page of the session's book (``book_with_your_data``: the quick profile,
cut, with a folder and a plugin) opened in headless Chromium, as a reader opens it (``tests/browser_check.py``):
no console error, no image that failed to load, no internal link to a missing page or anchor, no table or figure
wider than the content column without its own scroll box, and the search page finds "Corridor". The check is seen
to fail on a copy of the book with an image removed, a table made wider than the column and a dead link.

Where Chromium is missing the tests skip, except under CI (``$CI`` set, as ``.ci/run`` runs), where they fail:
``.ci/run`` installs Debian's ``chromium``."""

from __future__ import annotations

import os
import re
import shutil

import pytest
from browser_check import check_site, chromium

pytest.importorskip("playwright")

if chromium() is None:
    if os.environ.get("CI"):
        raise RuntimeError("no Chromium on this CI machine: .ci/run installs Debian's chromium (apt-get install chromium)")
    pytest.skip("no Chromium here (apt-get install chromium); .ci/run installs it", allow_module_level=True)


@pytest.fixture(scope="module")
def site(book_with_your_data):
    return book_with_your_data["root"] / "_build" / "html"


def test_every_page_of_the_book_opens_cleanly_and_search_finds_corridor(site):
    report = check_site(site)
    assert report["problems"] == {}, report["problems"]
    names = {p.relative_to(site).as_posix() for p in site.rglob("*.html")}
    guide = {f"book/guide/{n}.html" for n in ("getting_started", "data", "descriptors", "synthesizers", "command_line",
                                             "library", "rerun", "cluster", "performance", "troubleshooting")}
    assert guide <= names and "book/api/index.html" in names and "book/results/15_reproduction.html" in names
    assert report["pages"] >= 15 + len(guide) + 16 + 1  # the chapters, the guide, the API pages and the first page
    assert report["search_results"] > 0


def test_the_check_fails_on_a_removed_image_a_table_wider_than_the_column_and_a_dead_link(site, tmp_path):
    broken = tmp_path / "html"
    shutil.copytree(site, broken)
    page = broken / "book" / "results" / "15_reproduction.html"
    html = page.read_text()
    at = html.index("</h1>", html.index('<article class="bd-article"'))  # after the page's title
    html = (html[:at] + '</h1><table id="too-wide" style="width: 1500px"><tr><td>wide</td></tr></table>'
            '<a href="no-such-page.html">dead</a>' + html[at + len("</h1>"):])
    assert "too-wide" in html
    page.write_text(html)
    figure_page = broken / "book" / "results" / "05_novel_views.html"
    image = re.search(r'<img[^>]+src="([^"]+\.png)"', figure_page.read_text()).group(1)
    (figure_page.parent / image).resolve().unlink()
    problems = check_site(broken)["problems"]
    found = problems.get("book/results/15_reproduction.html", [])
    assert any("table#too-wide" in p and "wider than the content column" in p for p in found), found
    assert any("no-such-page.html" in p and "missing page" in p for p in found), found
    assert any(image in p and "did not load" in p for p in problems.get("book/results/05_novel_views.html", [])), problems
