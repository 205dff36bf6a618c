"""``report.html``: a report's Markdown as one self-contained web page.

The page is the same text as the Markdown report (converted with Python-Markdown), its
figures embedded as data URIs so that the single file can be mailed or archived, and
links to any videos in the folder (``*.mp4``, e.g. written by ``mjx-landing replay``),
which stay beside it. No JAX, no MuJoCo.
"""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path

import markdown

from mjx_landing.config import files

__all__ = ["IMAGE_TYPES", "image_sources", "markdown_to_html", "write_html"]

IMAGE_TYPES = {
    ".png": "image/png",
    ".jpg": "image/jpeg",
    ".jpeg": "image/jpeg",
    ".svg": "image/svg+xml",
}
_IMG_SRC = re.compile(r'(<img\b[^>]*\bsrc=")([^"]+)(")')

_CSS = """
body { font: 15px/1.45 system-ui, sans-serif; max-width: 72rem; margin: 2rem auto;
       padding: 0 1rem; color: #1d1f24; }
table { border-collapse: collapse; margin: 0.8rem 0; font-size: 0.92em; }
th, td { border: 1px solid #c9ccd3; padding: 0.25rem 0.55rem; text-align: left; }
th { background: #eef0f4; }
code { background: #f3f4f7; padding: 0 0.2rem; }
img, video { max-width: 100%; }
h1 { font-size: 1.6rem; } h2 { font-size: 1.25rem; margin-top: 2rem; }
"""


def markdown_to_html(text: str, title: str, extra: str = "") -> str:
    """A whole HTML document of Markdown ``text`` (pipe tables and fenced code), then the
    HTML fragment ``extra``. Markup in ``text`` is shown as text, not interpreted: labels
    such as a sweep's name come from users."""
    safe = text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    body = markdown.markdown(safe, extensions=["tables", "fenced_code"]) + extra
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>{html.escape(title)}</title>\n<style>{_CSS}</style>\n</head>\n"
        f"<body>\n{body}\n</body>\n</html>\n"
    )


def _embed(page: str, folder: Path) -> str:
    def repl(m: re.Match) -> str:
        src = m.group(2)
        path = folder / src
        kind = IMAGE_TYPES.get(path.suffix.lower())
        if src.startswith(("data:", "http:", "https:")) or kind is None or not path.is_file():
            return m.group(0)
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        return f"{m.group(1)}data:{kind};base64,{data}{m.group(3)}"

    return _IMG_SRC.sub(repl, page)


def image_sources(page: str) -> list[str]:
    """The ``src`` of every ``<img>`` of a page (data URIs included)."""
    return [m.group(2) for m in _IMG_SRC.finditer(page)]


def _videos_html(folder: Path) -> str:
    vids = sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*.mp4"))
    if not vids:
        return ""
    parts = ["<h2>Videos</h2>"]
    for v in vids:
        e = html.escape(v)
        parts.append(
            f'<p><video controls preload="metadata" src="{e}"></video><br><a href="{e}">{e}</a></p>'
        )
    return "\n".join(parts) + "\n"


def write_html(md_path: str | Path, out_path: str | Path | None = None) -> Path:
    """Write the page of the Markdown report ``md_path`` (default ``report.html`` beside
    it): figures embedded, videos of the folder linked. Returns its path."""
    md_path = Path(md_path)
    folder = md_path.parent
    text = md_path.read_text(encoding="utf-8")
    first = next((ln for ln in text.splitlines() if ln.startswith("# ")), "# Report")
    page = markdown_to_html(text, first[2:].strip(), _videos_html(folder))
    out = Path(out_path) if out_path is not None else folder / "report.html"
    return files.write_text(out, _embed(page, folder))
