"""Minimal HTML pages: a table and a list of figures."""

import html
import math

STYLE = """
body { font-family: sans-serif; margin: 1.5em; color: #222; max-width: 1100px; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: right; }
th { background: #eee; }
td.l, th.l { text-align: left; }
td.bad { color: #b00; font-weight: bold; }
figure { margin: 0.5em 0 1.5em 0; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #555; }
pre { background: #f6f6f6; padding: 0.6em; font-size: 0.8em; overflow-x: auto; }
h2 { border-bottom: 1px solid #ccc; padding-bottom: 0.2em; margin-top: 1.5em; }
"""


def esc(x):
    return html.escape("" if x is None else str(x))


def fmt(v, spec="%.4g"):
    if v is None:
        return ""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "−inf"
        return spec % v
    return str(v)


def table(header, rows, left=(), bad=None):
    """header: [str]; rows: [[cell]]; left: column indices aligned left; bad(row, col) → bool."""
    out = ["<table>", "<tr>" + "".join(
        '<th%s>%s</th>' % (' class="l"' if i in left else "", esc(h))
        for i, h in enumerate(header)) + "</tr>"]
    for r, row in enumerate(rows):
        cells = []
        for i, c in enumerate(row):
            cls = []
            if i in left:
                cls.append("l")
            if bad and bad(r, i):
                cls.append("bad")
            cells.append("<td%s>%s</td>" % (' class="%s"' % " ".join(cls) if cls else "",
                                            esc(c)))
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def figure(src, caption):
    return ('<figure><a href="%s"><img src="%s" alt="%s"></a><figcaption>%s</figcaption>'
            "</figure>" % (esc(src), esc(src), esc(caption), esc(caption)))


def page(title, body):
    return ("<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>%s</title>"
            "<style>%s</style></head><body>\n<h1>%s</h1>\n%s\n</body></html>\n"
            % (esc(title), STYLE, esc(title), body))
