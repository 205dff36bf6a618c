"""``report.html``: one page that parses, whose every image is embedded or exists, that
links the folder's videos, and that a headless browser renders (where one is installed)."""

from __future__ import annotations

import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest
from test_stats import make_fake_results

from mjx_landing.analysis import html, report

_VOID = ("img", "meta", "br", "hr", "link", "input")


class _Collect(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags: list[str] = []
        self.srcs: list[str] = []
        self.open: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        a = dict(attrs)
        if tag in ("img", "video") and "src" in a:
            self.srcs.append(a["src"])
        if tag not in _VOID:
            self.open.append(tag)

    def handle_endtag(self, tag):
        if tag in _VOID:  # <img ... /> reports an end tag too
            return
        assert self.open and self.open[-1] == tag, f"</{tag}> closes {self.open[-1:]}"
        self.open.pop()


def _parse(page: str) -> _Collect:
    c = _Collect()
    c.feed(page)
    c.close()
    assert not c.open, f"unclosed tags {c.open}"
    return c


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("rep")
    report.write_table2(make_fake_results(12, seed=4), out, title="Fake <sweep>")
    return out


def test_page_parses_and_embeds_every_figure(folder):
    page = (folder / "report.html").read_text(encoding="utf-8")
    c = _parse(page)
    assert "table" in c.tags and "h1" in c.tags
    assert "<title>Fake &lt;sweep&gt;</title>" in page
    imgs = html.image_sources(page)
    assert imgs and all(s.startswith("data:image/png;base64,") for s in imgs)
    # the same text as the Markdown: every section heading is on the page
    md = (folder / "table2.md").read_text(encoding="utf-8")
    for line in md.splitlines():
        if line.startswith("## "):
            assert line[3:].split(" (")[0] in page, line


def test_videos_are_linked_and_exist(folder, tmp_path):
    shutil.copytree(folder, tmp_path / "f")
    (tmp_path / "f" / "replay").mkdir()
    (tmp_path / "f" / "replay" / "exp2_FF_t0.mp4").write_bytes(b"\x00\x00\x00\x18ftypmp42")
    p = html.write_html(tmp_path / "f" / "table2.md")
    c = _parse(p.read_text(encoding="utf-8"))
    vids = [s for s in c.srcs if s.endswith(".mp4")]
    assert vids == ["replay/exp2_FF_t0.mp4"]
    assert all((p.parent / v).is_file() for v in vids)


def test_missing_image_stays_a_link(tmp_path):
    md = tmp_path / "r.md"
    md.write_text("# R\n\n![gone](gone.png)\n", encoding="utf-8")
    page = html.write_html(md).read_text(encoding="utf-8")
    assert html.image_sources(page) == ["gone.png"]


@pytest.mark.skipif(shutil.which("chromium") is None, reason="needs a headless chromium")
def test_headless_browser_renders_the_page(folder, tmp_path):
    shot = tmp_path / "page.png"
    res = subprocess.run(
        ["chromium", "--headless", "--no-sandbox", "--disable-gpu", f"--screenshot={shot}",
         "--window-size=1000,1400", (folder / "report.html").as_uri()],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert shot.is_file() and shot.stat().st_size > 10_000, res.stderr[-2000:]
