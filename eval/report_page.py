"""The leaderboard's documents: one self-contained HTML page and its Markdown twin.

:class:`Page` collects headings, paragraphs, tables, figures and preformatted blocks and
renders both documents; every string is escaped here (``html.escape``; Markdown cells also
escape ``|``).  The HTML page needs no network: inline CSS, plots as base64 PNG, and a small
inline script that makes every table sortable (click a header; numbers sort as numbers,
through each cell's ``data-v``) and filterable (a search box above it).  The layout fits a
1400 px window without sideways scrolling: the body is at most 1360 px wide, numbers do not
wrap, and a table wider than the page scrolls inside its own box.

Numbers are written for reading (:func:`num`): three significant digits, intervals as
``low – high`` in a column of their own with two.
"""

from __future__ import annotations

import base64
import html
import math
import pathlib
from collections.abc import Sequence

from eval.tables import md_escape

__all__ = ["Page", "Num", "num", "interval", "CSS", "SCRIPT"]

CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;margin:1.5em auto;max-width:1360px;color:#222;
line-height:1.45;padding:0 16px;box-sizing:border-box}
h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}h3{margin-top:1.6em}
.wrap{max-width:100%;overflow-x:auto;margin:.4em 0 .8em}
table{border-collapse:collapse;font-size:.86em}
th,td{border:1px solid #ddd;padding:.25em .4em;text-align:right;white-space:nowrap}
th{background:#f3f3f3;cursor:pointer;user-select:none;white-space:normal;vertical-align:bottom;min-width:3em;
max-width:8em}
th[data-dir=asc]::after{content:" \\25B2";font-size:.75em}th[data-dir=desc]::after{content:" \\25BC";font-size:.75em}
td.text,th.text{text-align:left}td.wrap-text{white-space:normal;min-width:16em;max-width:40em;text-align:left}
tbody tr:nth-child(even){background:#fafafa}tbody tr:hover{background:#eef5ff}
.meta{color:#555;font-size:.9em;max-width:75em}p{max-width:75em}
input.filter{font:inherit;font-size:.85em;padding:.2em .4em;margin:.3em 0 0;width:16em}
figure{margin:.6em 0}img{max-width:100%;height:auto;display:block}
pre{background:#f6f6f6;padding:.6em;overflow-x:auto;font-size:.85em}
details{margin:.4em 0}code{background:#f3f3f3;padding:0 .2em}
"""

SCRIPT = """
(function(){
  function key(td){var v=td.getAttribute("data-v");return v===null?td.textContent.trim().toLowerCase():parseFloat(v);}
  document.querySelectorAll("table.sortable").forEach(function(t){
    var body=t.tBodies[0],box=document.createElement("input");
    box.type="search";box.className="filter";box.placeholder="filter rows";box.setAttribute("aria-label","filter rows");
    t.parentNode.parentNode.insertBefore(box,t.parentNode);
    box.addEventListener("input",function(){
      var q=box.value.toLowerCase();
      Array.prototype.forEach.call(body.rows,function(r){r.style.display=r.textContent.toLowerCase().indexOf(q)<0?"none":"";});
    });
    Array.prototype.forEach.call(t.tHead.rows[0].cells,function(th,i){
      th.tabIndex=0;th.title="sort by this column";
      function sort(){
        var asc=th.getAttribute("data-dir")!=="asc",rows=Array.prototype.slice.call(body.rows);
        Array.prototype.forEach.call(t.tHead.rows[0].cells,function(h){h.removeAttribute("data-dir");});
        th.setAttribute("data-dir",asc?"asc":"desc");
        rows.sort(function(x,y){var a=key(x.cells[i]),b=key(y.cells[i]);return (a<b?-1:a>b?1:0)*(asc?1:-1);});
        rows.forEach(function(r){body.appendChild(r);});
      }
      th.addEventListener("click",sort);
      th.addEventListener("keydown",function(e){if(e.key==="Enter"){sort();}});
    });
  });
})();
"""


def num(x: float | None, digits: int = 3) -> str:
    """A number for reading: ``digits`` significant digits, ``inf`` for failures, ``–`` for none."""
    if x is None:
        return "–"
    if math.isinf(x):
        return "-inf" if x < 0 else "inf"
    return "0" if x == 0 else f"{x:.{digits}g}"


class Num:
    """A table cell holding a number: its text and the value it sorts by."""

    __slots__ = ("text", "value")

    def __init__(self, value: float | None, text: str | None = None):
        self.value = math.inf if value is None or (isinstance(value, float) and math.isnan(value)) else float(value)
        self.text = num(value) if text is None else text


def interval(low: float, high: float) -> Num:
    """An interval cell ``low – high`` (two significant digits), sorted by its upper end."""
    return Num(high, f"{num(low, 2)} – {num(high, 2)}")


def _sort_value(value: float) -> str:
    return "Infinity" if value == math.inf else "-Infinity" if value == -math.inf else repr(value)


class Page:
    """Builds the HTML and the Markdown text side by side (every string escaped here)."""

    def __init__(self, fig_dir: pathlib.Path):
        self.html: list[str] = []
        self.md: list[str] = []
        self.fig_dir = fig_dir
        self._n_fig = 0

    def heading(self, level: int, text: str, anchor: str | None = None) -> None:
        ident = f' id="{anchor}"' if anchor else ""
        self.html.append(f"<h{level}{ident}>{html.escape(text)}</h{level}>")
        self.md.append(f"{'#' * level} {md_escape(text)}\n")

    def para(self, text: str, cls: str | None = None) -> None:
        c = f' class="{cls}"' if cls else ""
        self.html.append(f"<p{c}>{html.escape(text)}</p>")
        self.md.append(md_escape(text) + "\n")

    def table(self, header: Sequence[str], rows: Sequence[Sequence[str | Num]], text_cols: int = 1,
              wrap_last: bool = False) -> None:
        """A sortable, filterable table; the first ``text_cols`` columns are text (left-aligned).

        ``wrap_last`` lets the last column wrap (long free text such as error messages).
        """
        def cls(i: int) -> str:
            if wrap_last and i == len(header) - 1:
                return ' class="wrap-text"'
            return ' class="text"' if i < text_cols else ""

        head = "".join(f"<th{cls(i)}>{html.escape(h)}</th>" for i, h in enumerate(header))
        body = []
        for row in rows:
            tds = []
            for i, v in enumerate(row):
                if isinstance(v, Num):
                    tds.append(f'<td{cls(i)} data-v="{_sort_value(v.value)}">{html.escape(v.text)}</td>')
                else:
                    tds.append(f"<td{cls(i)}>{html.escape(v)}</td>")
            body.append("<tr>" + "".join(tds) + "</tr>")
        self.html.append(f'<div class="wrap"><table class="sortable"><thead><tr>{head}</tr></thead>'
                         f"<tbody>{''.join(body)}</tbody></table></div>")
        self.md.append("| " + " | ".join(md_escape(h) for h in header) + " |")
        self.md.append("|" + "|".join(["---"] * text_cols + ["---:"] * (len(header) - text_cols)) + "|")
        self.md.extend("| " + " | ".join(md_escape(v.text if isinstance(v, Num) else v) for v in r) + " |"
                       for r in rows)
        self.md.append("")

    def figure(self, png: bytes | None, alt: str) -> None:
        if png is None:
            return
        self._n_fig += 1
        name = f"figure-{self._n_fig:02d}.png"
        (self.fig_dir / name).write_bytes(png)
        data = base64.b64encode(png).decode()
        self.html.append(f'<figure><img alt="{html.escape(alt, quote=True)}" src="data:image/png;base64,{data}">'
                         "</figure>")
        self.md.append(f"![{md_escape(alt)}](figures/{name})\n")

    def pre(self, summary: str, text: str) -> None:
        self.html.append(f"<details><summary>{html.escape(summary)}</summary><pre>{html.escape(text)}</pre></details>")
        fence = "````" if "```" in text else "```"
        self.md.append(f"{md_escape(summary)}:\n\n{fence}\n{text}\n{fence}\n")

    def render_html(self, title: str) -> str:
        return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
                "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
                f"<title>{html.escape(title)}</title><style>{CSS}</style></head><body>\n"
                + "\n".join(self.html) + f"\n<script>{SCRIPT}</script>\n</body></html>\n")
