"""The reports in headless Chromium: they load from the file with no console error, no failed
or off-file request, every image and plot drawn at a non-zero size; and a log's HTML and
script (metadata, topic names, frame ids) are shown as text, never run."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

from .browser import Browser, Page
from .hostile import MARKERS

_FIGURES = """JSON.stringify({
  images: [...document.images].map(i => ({w: i.naturalWidth, h: i.naturalHeight,
                                          shown: i.getBoundingClientRect().width * i.getBoundingClientRect().height,
                                          done: i.complete})),
  plots: [...document.querySelectorAll('div.plot')].map(d => ({id: d.id,
          area: d.getBoundingClientRect().width * d.getBoundingClientRect().height,
          svgs: d.querySelectorAll('svg.main-svg').length,
          traces: d.querySelectorAll('g.trace').length})),
  specs: document.querySelectorAll('script.plot-spec').length
})"""

#: where screenshots are kept for the record (the test's tmp folder is copied there too)
SCREENSHOT_DIR = Path(__file__).resolve().parents[2] / "build" / "screenshots"


def _figures(page: Page) -> dict[str, Any]:
    out: dict[str, Any] = json.loads(page.evaluate(_FIGURES))
    return out


def _check_page(browser: Browser, path: Path, shot: Path) -> tuple[dict[str, Any], Page]:
    page = browser.open_page(path.resolve().as_uri())
    figs = _figures(page)
    log = page.log()
    page.screenshot(shot)
    SCREENSHOT_DIR.mkdir(parents=True, exist_ok=True)
    shutil.copy(shot, SCREENSHOT_DIR / shot.name)
    assert log.problems() == [], f"{path}: {log.problems()}"
    assert figs["images"], f"{path}: no image on the page"
    for img in figs["images"]:
        assert img["done"] and img["w"] > 0 and img["h"] > 0 and img["shown"] > 0, f"{path}: image {img}"
    assert len(figs["plots"]) == figs["specs"]
    for plot in figs["plots"]:
        assert plot["area"] > 0 and plot["svgs"] > 0 and plot["traces"] > 0, f"{path}: plot {plot}"
    assert shot.stat().st_size > 10_000
    return figs, page


def test_trial_and_set_reports_render_cleanly(chromium: str, rigid_results: Path, tmp_path: Path) -> None:
    trial = next(p for p in rigid_results.iterdir() if p.is_dir())
    with Browser(chromium) as browser:
        figs, _ = _check_page(browser, trial / "report.html", tmp_path / "trial_report.png")
        # the shared rigid trial has mocap, contact truth and a replay: power, torque, the torque
        # residual against the twin, detector signal and estimator error are interactive; head
        # path, advance, Fig. D and the gait diagram static
        assert len(figs["plots"]) == 5 and len(figs["images"]) == 4
        set_figs, page = _check_page(browser, rigid_results / "report.html", tmp_path / "set_report.png")
        assert len(set_figs["images"]) == 2 and not set_figs["plots"]
        href = page.evaluate("document.querySelector('#trials a').href")
        assert href == (trial / "report.html").resolve().as_uri()


def test_hostile_log_strings_are_text_not_code(chromium: str, hostile_results: Path, tmp_path: Path) -> None:
    trial = next(p for p in hostile_results.iterdir() if p.is_dir())
    with Browser(chromium) as browser:
        for path in (trial / "report.html", hostile_results / "report.html"):
            page = browser.open_page(path.resolve().as_uri())
            log = page.log()
            assert log.dialogs == [], log.dialogs
            assert log.problems() == [], log.problems()
            assert page.evaluate("typeof window.__cobra_pwned") == "undefined"
            assert page.evaluate("document.getElementById('cobra-injected')") is None
            assert page.evaluate("document.querySelectorAll('[onerror]').length") == 0
            # only the page's own scripts: plotly and its init (when it has plots) and JSON specs
            n_exec = page.evaluate("[...document.scripts].filter(s => !s.type).length")
            assert n_exec in (0, 2)
            if path.parent == trial:
                text = page.evaluate("document.body.innerText")
                shown = [m for m in MARKERS if m in text]
                assert shown == list(MARKERS), f"hostile strings not shown as text: {set(MARKERS) - set(shown)}"
                shot = page.screenshot(tmp_path / "hostile_report.png")
                SCREENSHOT_DIR.mkdir(parents=True, exist_ok=True)
                shutil.copy(shot, SCREENSHOT_DIR / shot.name)
            else:
                assert "hostile_<i>trial</i>" in page.evaluate("document.body.innerText")
