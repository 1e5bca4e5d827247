"""Self-contained HTML reports: one page per trial and one for the set, from result folders.

The pages open from a file with no network: figures are embedded (PNG data URIs), plotly.js
is inlined, and a Content-Security-Policy allows only the page's own two scripts (by their
SHA-256), data: images and no connection at all. Every string from a log reaches the page
through Jinja2 with autoescaping on (plot specs through its ``tojson`` filter), so nothing a
log carries can become markup or code; the policy is a second wall behind that.
"""

from __future__ import annotations

import base64
import hashlib
import re
from functools import lru_cache
from pathlib import Path
from typing import Any

from cobra_twin.errors import ReportError

REPORT_NAME = "report.html"

#: Draws every ``<script type="application/json" class="plot-spec">`` into the div before it.
_INIT_JS = """\
document.querySelectorAll('script.plot-spec').forEach(function (el) {
  var spec = JSON.parse(el.textContent);
  var div = document.getElementById(el.dataset.target);
  Plotly.newPlot(div, spec.data, spec.layout, {responsive: true, displaylogo: false});
});
"""


@lru_cache(maxsize=1)
def _plotly_js() -> str:
    from plotly.offline import get_plotlyjs  # type: ignore[import-untyped]

    js: str = get_plotlyjs()
    if re.search("</script", js, re.IGNORECASE):  # not js.lower(): a second 5 MB copy
        raise ReportError("the installed plotly.js bundle contains '</script' and cannot be inlined; "
                          "reinstall plotly")
    return js


def _sha256(text: str) -> str:
    return "'sha256-" + base64.b64encode(hashlib.sha256(text.encode("utf-8")).digest()).decode("ascii") + "'"


def content_policy(scripts: list[str]) -> str:
    """The page's CSP: only ``scripts`` (by hash) run; images from data: only; no requests."""
    hashes = " ".join(_sha256(s) for s in scripts)
    return (f"default-src 'none'; script-src {hashes or chr(39) + 'none' + chr(39)}; "
            "style-src 'unsafe-inline'; img-src data: blob:; font-src data:; connect-src 'none'; "
            "base-uri 'none'; form-action 'none'")


@lru_cache(maxsize=1)
def _environment() -> Any:
    from jinja2 import Environment, PackageLoader, StrictUndefined

    return Environment(loader=PackageLoader("cobra_twin.reports", "templates"), autoescape=True,
                       undefined=StrictUndefined, trim_blocks=True, lstrip_blocks=True)


def write_page(path: Path, template: str, *, has_plots: bool, **context: Any) -> Path:
    """Write the page ``template`` with ``context`` (escaped), plotly.js and the init script when
    ``has_plots``, under the content policy for exactly those scripts, to ``path`` through a
    temporary sibling (never a half-written report).

    The page goes to the file as the template engine yields it, never held whole: with
    plotly.js inlined it is over 5 MB, and its text and its UTF-8 bytes were two copies at once.
    """
    scripts = [_plotly_js(), _INIT_JS] if has_plots else []
    tpl = _environment().get_template(template)
    tmp = path.with_name(f".{path.name}.part")
    try:
        tpl.stream(scripts=scripts, csp=content_policy(scripts), **context).dump(str(tmp), encoding="utf-8")
        tmp.replace(path)
    except OSError as err:
        raise ReportError(f"cannot write the report {path}: {err}") from err
    return path


def write_trial_report(folder: str | Path) -> Path:
    """Write ``report.html`` into one trial's result folder, from the folder alone.

    Raises
    ------
    ReportError
        ``folder`` is not a complete result folder, or a file in it cannot be read or written.
    """
    from cobra_twin.reports.folder import TrialResults
    from cobra_twin.reports.trial_page import build_trial_page

    res = TrialResults.open(folder)
    page = build_trial_page(res)
    return write_page(res.path / REPORT_NAME, "trial.html.j2", has_plots=any(s.plot is not None for s in page.sections),
                      page=page)


def write_set_report(out_dir: str | Path) -> Path:
    """Write ``report.html`` for the set of trials in ``out_dir`` (the folders ``analyze``
    wrote there and its ``summary.json``), linking each trial's page.

    Raises
    ------
    ReportError
        ``out_dir`` holds neither a summary nor a trial folder, or a file cannot be read or written.
    """
    from cobra_twin.reports.set_page import build_set_page

    out = Path(out_dir)
    page = build_set_page(out)
    return write_page(out / REPORT_NAME, "set.html.j2", has_plots=False, page=page)


def write_reports(out_dir: str | Path) -> list[Path]:
    """Every trial's page in ``out_dir`` and the set's page, written afresh; returns their paths
    (the set's last)."""
    from cobra_twin.reports.set_page import trial_folders

    out = Path(out_dir)
    pages = [write_trial_report(f) for f in trial_folders(out)]
    return pages + [write_set_report(out)]
