"""documentation/index.html of both FMUs in a real browser (Debian's chromium, driven by
Playwright through its executable_path), offline, as FMU browsers show it: no console
error, every image loaded, nothing fetched from or linked to outside the FMU's folder,
one table row per variable, the equations typeset (no preformatted block left). Skipped
where chromium or Playwright is missing, except with MUSCLE_FMU_REQUIRE_BROWSER=1 (CI).
MUSCLE_FMU_SCREENSHOT=docs/fmu_documentation.png keeps a screenshot of the 3.0 FMU's page
from its first equations on (how docs/ got its copy)."""
import os
import shutil
from pathlib import Path
from urllib.parse import urljoin

import fmpy
import pytest

from muscle_fmu.model.variables import VARIABLES

REQUIRED = os.environ.get("MUSCLE_FMU_REQUIRE_BROWSER") == "1"


def chromium() -> str:
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None:
        if REQUIRED:
            pytest.fail("chromium is required here (MUSCLE_FMU_REQUIRE_BROWSER=1): apt-get install chromium")
        pytest.skip("chromium not installed (Debian package chromium)")
    return path


@pytest.fixture(scope="module")
def browser():
    executable = chromium()
    if REQUIRED:
        from playwright.sync_api import sync_playwright
    else:
        sync_playwright = pytest.importorskip("playwright.sync_api").sync_playwright
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=executable, args=["--no-sandbox"])
        yield b
        b.close()


@pytest.mark.parametrize("which", ["2.0", "3.0"])
def test_the_documentation_page_in_a_browser(browser, fmu_path, fmu3_path, tmp_path, which):
    fmu = fmu_path if which == "2.0" else fmu3_path
    folder = Path(fmpy.extract(str(fmu), unzipdir=str(tmp_path / "u"))) / "documentation"
    page = browser.new_page(viewport={"width": 1100, "height": 900})
    problems, requested = [], []
    page.on("console", lambda m: problems.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: problems.append(str(e)))
    page.on("request", lambda r: requested.append(r.url))
    url = (folder / "index.html").as_uri()
    page.goto(url)
    page.wait_for_load_state("networkidle")
    assert problems == []
    images = page.eval_on_selector_all("img", "els => els.map(e => [e.getAttribute('src'), e.complete, e.naturalWidth])")
    assert len(images) >= 2 and all(done and width > 0 for _, done, width in images), images
    inside = folder.as_uri() + "/"
    assert requested and all(u.startswith(inside) for u in requested), requested
    links = page.eval_on_selector_all("a[href]", "els => els.map(e => e.getAttribute('href'))")
    assert all(urljoin(url, h).startswith(inside) or h.startswith("#") for h in links), links
    rows = page.eval_on_selector_all("table#variables tr", "els => els.length")
    assert rows == len(VARIABLES) + 1                                  # the header, then one per variable
    names = page.eval_on_selector_all("table#variables tr td:nth-child(2)", "els => els.map(e => e.textContent)")
    assert names == [v.name for v in VARIABLES]
    assert page.eval_on_selector_all("pre", "els => els.length") == 0
    assert page.eval_on_selector_all("table.equations tr", "els => els.length") >= 25
    keep = os.environ.get("MUSCLE_FMU_SCREENSHOT")
    if keep and which == "3.0":
        top = page.evaluate("() => [...document.querySelectorAll('h2')].find(h => h.textContent.startsWith('1. '))"
                            ".getBoundingClientRect().top + window.scrollY")
        page.screenshot(path=keep, clip={"x": 0, "y": top - 20, "width": 1100, "height": 1200}, full_page=True)
    page.close()
