"""The report pages open in headless Chromium without a JavaScript error, without a network
request, and with every figure drawn (each trace with data has a line or bars on screen).

Chromium is Debian's ``chromium`` package (``.ci/run`` installs it); without it the test
skips, saying so.  The logs are written from the golden arrays (tests/golden, 2 s of each
scenario), so no simulation runs here.  The check is a small script put first in a copy of
each page: it records ``error`` and ``unhandledrejection`` events and ``console.error``
calls, then, after ``load``, what every plot drew, into a ``<pre>`` that
``chromium --dump-dom`` prints.
"""

from __future__ import annotations

import html
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from twin.report import build_report

sys.path.insert(0, str(Path(__file__).parent / "golden"))
from record import CASES, write_golden_log  # noqa: E402

CHROMIUM = next((shutil.which(n) for n in ("chromium", "chromium-browser")
                 if shutil.which(n)), None)
pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="no chromium on PATH (Debian: apt-get install -y chromium)")

PROBE = """<script>
window.__errors = [];
window.addEventListener('error', e => __errors.push('error: ' + (e.message || e)));
window.addEventListener('unhandledrejection', e => __errors.push('rejection: ' + e.reason));
(function () { const ce = console.error;
  console.error = function (...a) { __errors.push('console.error: ' + a.join(' '));
                                    ce.apply(console, a); }; })();
window.addEventListener('load', () => setTimeout(() => {
  let plots = [];
  try {
    plots = [...document.querySelectorAll('div.plot')].map(d => {
      const traces = [...d.querySelectorAll('.scatterlayer g.trace')].map(g => {
        const tr = g.__data__[0].trace, y = tr.y || [];
        let n = 0; for (let i = 0; i < y.length; i++) if (Number.isFinite(y[i])) n++;
        const line = g.querySelector('path.js-line');
        return {name: tr.name, n: n, drawn: !!line && (line.getAttribute('d') || '').length > 2};
      });
      const bars = [...d.querySelectorAll('.barlayer .point path')]
        .filter(p => (p.getAttribute('d') || '').length > 2).length;
      return {id: d.id, data: (d.data || []).length, svg: d.querySelectorAll('svg.main-svg').length,
              traces: traces, bars: bars};
    });
  } catch (e) { __errors.push('probe: ' + e); }
  const pre = document.createElement('pre');
  pre.id = 'browser-check';
  pre.textContent = JSON.stringify({errors: __errors, plots: plots,
    resources: performance.getEntriesByType('resource').map(r => r.name)});
  document.body.appendChild(pre);
}, 200));
</script>"""


def _golden_log(case, tmp_path):
    return write_golden_log(case, tmp_path / f"{case}.mcap", block=100)


def _open(page, tmp_path) -> dict:
    """What the probe recorded on ``page`` in headless Chromium."""
    text = page.read_text(encoding="utf-8")
    probed = tmp_path / "probed.html"
    probed.write_text(text.replace("<head>", "<head>" + PROBE, 1), encoding="utf-8")
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
           "--host-resolver-rules=MAP * ~NOTFOUND", f"--user-data-dir={tmp_path / 'profile'}",
           "--virtual-time-budget=30000", "--dump-dom", probed.as_uri()]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    m = re.search(r"<pre id=\"browser-check\">(.*?)</pre>", done.stdout, re.S)
    assert m, f"no probe output from chromium (exit {done.returncode}): {done.stderr[-800:]}"
    return json.loads(html.unescape(m.group(1)))


@pytest.mark.parametrize("cases", [("free-motion-none", "free-motion-sigmoid"),
                                   ("force-feedback",), ("contact",)], ids=lambda c: c[0])
def test_report_page_renders_in_chromium(cases, tmp_path):
    logs = [_golden_log(c, tmp_path) for c in cases]
    out = tmp_path / "report"
    build_report(logs if len(logs) > 1 else logs[0], out)
    got = _open(out / "report.html", tmp_path)
    assert got["errors"] == []
    assert got["resources"] == []  # nothing fetched: the page is self-contained
    plots = got["plots"]
    want = {"free-motion": 6 + 2, "force-feedback": 1 + 2 + 2, "contact": 2 + 2}
    scenario = CASES[cases[0]][0]
    assert len(plots) >= want[scenario]  # figures of the scenario + wrench and closure
    for p in plots:
        assert p["data"] > 0 and p["svg"] > 0, p["id"]
        lines = [t for t in p["traces"] if t["n"] >= 2]
        assert lines or p["bars"], f"{p['id']}: nothing to draw"
        assert all(t["drawn"] for t in lines), (p["id"], [t for t in lines if not t["drawn"]])
    if scenario == "force-feedback":  # the A1..A7 x push bars (the pushes the log holds)
        assert max(p["bars"] for p in plots) >= 7
    if len(cases) == 2:  # both runs' traces in each free-motion figure
        names = [t["name"] for t in plots[0]["traces"]]
        assert any("smoothing=none" in n for n in names)
        assert any("smoothing=sigmoid" in n for n in names)
