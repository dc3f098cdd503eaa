"""The built book as a reader sees it: every page opened in headless Chromium (Debian's ``chromium``, driven by
playwright with the system browser), and what a reader would notice listed as problems.

A page has a problem when the browser logs a console error or an uncaught exception, an image fails to load, an
internal link points to a missing page or anchor, or a table, image or figure reaches past the right edge of the
content column without a scroll box of its own. Requests that leave the machine (a CDN's MathJax) are not made
(the tests run offline); they are listed apart, not counted as problems. ``python tests/browser_check.py
_build/html`` prints the problems of a built book.
"""

from __future__ import annotations

import re
import shutil
import sys
from pathlib import Path
from urllib.parse import unquote, urlsplit

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome")

# Elements that must fit the content column or sit in a scroll box that does.
WIDE_ELEMENTS = "table, img, figure, svg, pre, .cell_output"

# For each element past the column's right edge, is an ancestor inside the column a scroll box (its overflow-x
# auto or scroll) that itself fits? Returns the offenders' descriptions.
OVERFLOW_SCRIPT = """
([selector, tolerance]) => {
  const column = document.querySelector('article.bd-article') || document.querySelector('main');
  if (!column) return ['no content column (article.bd-article) on the page'];
  const right = column.getBoundingClientRect().right + tolerance;
  const out = [];
  for (const el of column.querySelectorAll(selector)) {
    const box = el.getBoundingClientRect();
    if (box.width === 0 || box.right <= right) continue;
    let scrolled = false;
    for (let up = el.parentElement; up && up !== column; up = up.parentElement) {  // the column scrolling whole is the fault
      const style = getComputedStyle(up);
      if (['auto', 'scroll'].includes(style.overflowX) && up.getBoundingClientRect().right <= right) {
        scrolled = true; break;
      }
    }
    if (!scrolled) {
      const what = el.tagName.toLowerCase() + (el.id ? '#' + el.id : '') +
                   (el.className && typeof el.className === 'string' ? '.' + el.className.split(' ')[0] : '');
      out.push(`${what} is ${Math.round(box.right - right + tolerance)} px wider than the content column`);
    }
  }
  return out;
}
"""

REFRESH = re.compile(r'<meta[^>]+http-equiv="refresh"[^>]+content="\d+;\s*url=([^"]+)"', re.I)

BROKEN_IMAGES_SCRIPT = """
() => Array.from(document.images).filter(img => !(img.complete && img.naturalWidth > 0)).map(img => img.getAttribute('src'))
"""


def chromium() -> str | None:
    """The system Chromium's path, or None."""
    for name in CHROMIUM_NAMES:
        found = shutil.which(name)
        if found:
            return found
    return None


def pages(site: Path) -> list[Path]:
    """The book's HTML pages (Sphinx's own generated index and search pages are checked apart)."""
    skip = {"genindex.html", "search.html", "py-modindex.html"}
    return sorted(p for p in site.rglob("*.html") if p.name not in skip and "_static" not in p.parts
                  and "_sources" not in p.parts and "_images" not in p.parts)


def anchors_of(page: Path, cache: dict) -> set[str]:
    """The ids a page defines (the targets of ``page.html#id``)."""
    if page not in cache:
        from bs4 import BeautifulSoup

        soup = BeautifulSoup(page.read_text(errors="replace"), "html.parser")
        cache[page] = {el["id"] for el in soup.find_all(id=True)} | {el["name"] for el in soup.find_all("a", attrs={"name": True})}
    return cache[page]


def dead_links(page: Path, hrefs: list[str], site: Path, cache: dict) -> list[str]:
    """The internal links of ``page`` whose target page or anchor is missing."""
    out = []
    for href in dict.fromkeys(hrefs):
        parts = urlsplit(href)
        if parts.scheme or href.startswith("//"):  # http(s), mailto, javascript: not internal
            continue
        target = (page.parent / unquote(parts.path)).resolve() if parts.path else page
        if target.is_dir():
            target = target / "index.html"
        if not target.exists():
            out.append(f"link {href!r} points to a missing page")
        elif parts.fragment and target.suffix == ".html" and unquote(parts.fragment) not in anchors_of(target, cache):
            out.append(f"link {href!r} points to a missing anchor")
    return out


def check_site(site: Path, search_for: str = "Corridor", tolerance: float = 1.0) -> dict:
    """Open every page of the built book ``site`` and its search page; return ``{"problems": {page: [...]},
    "pages": n, "external": [urls not fetched], "search_results": n}``."""
    from playwright.sync_api import sync_playwright

    site = Path(site).resolve()
    problems: dict[str, list[str]] = {}
    external: set[str] = set()
    cache: dict = {}
    found = pages(site)
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium(), args=["--no-sandbox"])
        context = browser.new_context(viewport={"width": 1280, "height": 900})

        def route(r):
            if r.request.url.startswith("file:"):
                return r.continue_()
            external.add(r.request.url)
            return r.abort()

        context.route("**/*", route)
        page = context.new_page()
        logged: list[str] = []
        page.on("console", lambda m: logged.append(f"console {m.type}: {m.text}") if m.type == "error" else None)
        page.on("pageerror", lambda e: logged.append(f"uncaught error: {e}"))
        page.on("requestfailed", lambda r: logged.append(f"failed to load {r.url}") if r.url.startswith("file:") else None)
        for path in found:
            redirect = REFRESH.search(path.read_text(errors="replace"))
            if redirect:  # a redirect page (the root index.html): its target must exist; the target is checked itself
                issues = dead_links(path, [redirect.group(1)], site, cache)
                if issues:
                    problems[str(path.relative_to(site))] = issues
                continue
            logged.clear()
            page.goto(path.as_uri(), wait_until="load")
            page.wait_for_timeout(50)
            shown = path
            issues = [line for line in logged if "net::ERR_FAILED" not in line or "file:" in line]
            issues += [f"image {src!r} did not load" for src in page.evaluate(BROKEN_IMAGES_SCRIPT)]
            hrefs = page.eval_on_selector_all("a[href]", "els => els.map(a => a.getAttribute('href'))")
            issues += dead_links(shown, hrefs, site, cache)
            issues += page.evaluate(OVERFLOW_SCRIPT, [WIDE_ELEMENTS, tolerance])
            if issues:
                problems[str(path.relative_to(site))] = issues
        page.goto((site / "search.html").as_uri() + f"?q={search_for}", wait_until="load")
        try:
            page.wait_for_selector("#search-results ul.search li", timeout=20000)
        except Exception:  # noqa: BLE001 - no result in time is the finding itself
            pass
        results = page.eval_on_selector_all("#search-results ul.search li", "els => els.length")
        browser.close()
    return {"problems": problems, "pages": len(found), "external": sorted(external), "search_results": results}


if __name__ == "__main__":
    report = check_site(Path(sys.argv[1] if len(sys.argv) > 1 else "_build/html"))
    for name, issues in report["problems"].items():
        print(name)
        for issue in issues:
            print("   ", issue)
    print(f"{report['pages']} pages, {len(report['problems'])} with problems; search results: {report['search_results']}; "
          f"not fetched (external): {len(report['external'])}")
    for url in report["external"]:
        print("   ", url)
