"""The self-contained HTML page: formatted tables and interactive plotly figures.

plotly.js is inlined once in the page's head (no network at view time); each figure is a
``<div>`` and a ``Plotly.newPlot`` call on its JSON (arrays as base64 typed arrays).  A page
is a list of sections ``(heading, items)``; an item is ``("html", text)`` (trusted markup
built by ``twin.report``) or ``("figure", caption, plotly Figure)``.
"""

from __future__ import annotations

from html import escape

CSS = """body{font-family:sans-serif;max-width:1250px;margin:auto;padding:1em;color:#222}
table{border-collapse:collapse;margin:0.5em 0}th,td{border:1px solid #ccc;padding:2px 8px;
text-align:left;font-size:88%}th{background:#f4f4f4}td{font-variant-numeric:tabular-nums}
.plot{width:100%;margin:0.3em 0 1.2em 0;border:1px solid #eee}
.caption{font-size:88%;color:#444;margin:0 0 0.2em 0}.note{background:#fff8e6;
border-left:4px solid #e0a000;padding:0.4em 0.8em;font-size:92%}
.warning{color:#a60}.error{color:#c00}"""

#: Options of every figure: zoom and pan, no plotly logo, no network (no MathJax, no
#: link to plotly's cloud editor).
CONFIG = '{"responsive": true, "displaylogo": false, "showLink": false, "scrollZoom": true}'


def _plotly_js() -> str:
    from plotly.offline import get_plotlyjs

    return get_plotlyjs()


def _figure(n: int, caption: str, fig) -> str:
    spec = fig.to_json(validate=False).replace("</", "<\\/")  # no "</script>" in the JSON
    div = f"fig-{n}"
    return (f"<p class='caption'>{escape(caption)}</p><div id='{div}' class='plot'></div>"
            f"<script>(function(){{var f={spec};Plotly.newPlot('{div}',f.data,f.layout,"
            f"{CONFIG});}})();</script>")


def events(evs) -> str:
    rows = "".join(f"<tr class='{escape(lvl)}'><td>{t:.3f}</td><td>{escape(lvl)}</td>"
                   f"<td>{escape(text)}</td></tr>" for t, lvl, text in evs)
    return f"<table><tr><th>t (s)</th><th>level</th><th>text</th></tr>{rows}</table>"


def render(title: str, sources: list[str], sections) -> str:
    """The page: ``title``, the log files read, then ``sections``."""
    parts = ["<!DOCTYPE html><html><head><meta charset='utf-8'>",
             f"<title>{escape(title)}</title><style>{CSS}</style>",
             f"<script>{_plotly_js()}</script></head><body>",
             f"<h1>{escape(title)}</h1>",
             "<p>Built from the log" + ("s" if len(sources) > 1 else "") + " alone: "
             + ", ".join(f"<code>{escape(s)}</code>" for s in sources)
             + ". Plots: drag to zoom, double-click to reset, click a legend entry to hide "
               "a trace.</p>"]
    n = 0
    for heading, items in sections:
        parts.append(f"<h2>{escape(heading)}</h2>")
        for item in items:
            if item[0] == "html":
                parts.append(item[1])
            else:
                n += 1
                parts.append(_figure(n, item[1], item[2]))
    parts.append("</body></html>")
    return "\n".join(parts)
