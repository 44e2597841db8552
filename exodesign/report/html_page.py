"""The frame of the toolkit's offline pages (``report.html``, ``sweep.html``): one self-contained
HTML file, Plotly's JavaScript embedded (``plotly.offline.get_plotlyjs``, no network), the page's
numbers in ``<script type="application/json">`` elements, the shared style."""
from __future__ import annotations

import base64
import gzip
import html
import json
import re
from importlib.resources import files

import numpy as np

#: Style shared by the pages (each adds its own).
BASE_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;font-size:15px;margin:0 1.5em 2em;color:#222;background:#fff}
h1{font-size:1.4em;margin:.6em 0 .2em} h2{font-size:1.15em;border-bottom:1px solid #ddd;margin-top:1.4em}
.note{color:#555;font-size:.9em} code{background:#f3f3f3;padding:0 .2em;border-radius:3px}
table{border-collapse:collapse;font-size:.85em} th,td{border:1px solid #ddd;padding:2px 6px;text-align:right}
th{background:#f6f6f6;position:sticky;top:0} td:first-child,th:first-child{text-align:left}
td.ok{color:#1a7f37} td.bad{color:#c62828;font-weight:600}
"""


def asset(name: str) -> str:
    """The text of ``exodesign/report/assets/<name>``: the pages' style sheets and scripts."""
    return files("exodesign.report").joinpath("assets", name).read_text(encoding="utf-8")


def inline_html(text: str) -> str:
    """A sentence of the reports with Markdown's inline marks (``code``, **bold**) as HTML, the
    rest escaped."""
    out = html.escape(str(text))
    out = re.sub(r"`([^`]*)`", r"<code>\1</code>", out)
    return re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", out)


def rounded(x, nd: int):
    """``x`` rounded to ``nd`` decimals as nested lists (NaN/inf → None)."""
    a = np.round(np.asarray(x, dtype=np.float64), nd)
    if a.ndim == 0:
        return float(a) if np.isfinite(a) else None
    finite = np.isfinite(a)
    if finite.all():
        return a.tolist()
    out = a.astype(object)
    out[~finite] = None
    return out.tolist()


def rounded_parts(parts, nd: int) -> list:
    """Each array of ``parts`` (a list of lists of arrays [n_i, …], the same trailing shape) as
    :func:`rounded` gives it, rounded in one pass."""
    flat = [np.asarray(a, dtype=np.float64) for row in parts for a in row]
    if not flat:
        return [[] for _ in parts]
    whole = rounded(np.concatenate(flat), nd)
    out, at, k = [], 0, 0
    for row in parts:
        cells = []
        for _ in row:
            n = len(flat[k])
            cells.append(whole[at:at + n])
            at, k = at + n, k + 1
        out.append(cells)
    return out


def script_json(obj) -> str:
    """JSON for a <script type="application/json"> element."""
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")


#: The ``type`` of a packed data block: gzip-compressed JSON, base64-encoded.
PACKED_TYPE = "application/gzip+base64"

#: JavaScript of a packed page: ``exoUnpack(id)`` → a Promise of the block's parsed JSON.
UNPACK_JS = """
async function exoUnpack(id) {
  const text = document.getElementById(id).textContent.trim();
  const bytes = Uint8Array.from(atob(text), c => c.charCodeAt(0));
  const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream('gzip'));
  return JSON.parse(await new Response(stream).text());
}
"""


def packed_json(obj) -> str:
    """``obj`` as JSON, gzip-compressed (no time stamp: the same bytes for the same data) and
    base64-encoded, for a ``<script type="application/gzip+base64">`` element."""
    raw = json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()
    return base64.b64encode(gzip.compress(raw, compresslevel=6, mtime=0)).decode("ascii")


def page_blocks(page: str) -> dict:
    """{id: parsed JSON} of every data block of a page :func:`html_page` wrote (packed or not)."""
    out = {}
    for kind, key, text in re.findall(r'<script type="(application/json|application/gzip\+base64)" id="([^"]+)">(.*?)</script>',
                                      page, re.S):
        out[html.unescape(key)] = (json.loads(text) if kind == "application/json" else
                                   json.loads(gzip.decompress(base64.b64decode(text))))
    return out


def html_page(title: str, body: str, *, css: str = "", data: dict | None = None, script: str = "",
              body_attrs: str = "", packed: bool = False) -> str:
    """The whole page: ``title`` (escaped here), ``body`` (HTML), the style (:data:`BASE_CSS` and
    ``css``), each ``data`` item as ``<script type="application/json" id=key>``, plotly.js and the
    page's ``script`` last: the body's HTML is parsed, and can be painted, before any script runs.
    ``packed``: the data blocks as :func:`packed_json` (a few times smaller), which the page's
    script reads with ``await exoUnpack(id)`` (:data:`UNPACK_JS`, defined ahead of it)."""
    from plotly.offline import get_plotlyjs

    if packed:
        blocks = "".join(f'<script type="{PACKED_TYPE}" id="{html.escape(k)}">{packed_json(v)}</script>\n'
                         for k, v in (data or {}).items())
        script = UNPACK_JS + script
    else:
        blocks = "".join(f'<script type="application/json" id="{html.escape(k)}">{script_json(v)}</script>\n'
                         for k, v in (data or {}).items())
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<style>{BASE_CSS}{css}</style>
</head><body{' ' + body_attrs if body_attrs else ''}>{body}
{blocks}<script>{get_plotlyjs()}</script>
<script>{script}</script>
</body></html>
"""
