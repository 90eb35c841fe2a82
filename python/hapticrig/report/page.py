"""The HTML page: sections of paragraphs, tables and PNG figures, readable offline.

The page records, once loaded, how many of its images actually decoded, in
``<body data-images-loaded="N/M">``, so a headless browser test can check
that every figure loads rather than only that the files exist.
"""

from __future__ import annotations

import html
import os
import shutil
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["Figure", "Report", "Section", "Table"]


@dataclass
class Table:
    """A table: a header row and data rows (cells are formatted with ``str``)."""

    header: Sequence[str]
    rows: Sequence[Sequence[object]]
    caption: str = ""

    def __post_init__(self) -> None:
        for i, row in enumerate(self.rows):
            if len(row) != len(self.header):
                raise ValueError(
                    f"table '{self.caption}': row {i} has {len(row)} cells, "
                    f"the header has {len(self.header)}"
                )


@dataclass
class Figure:
    """A PNG figure; ``path`` is copied beside the page."""

    path: Path
    caption: str


@dataclass
class Section:
    title: str
    paragraphs: list[str] = field(default_factory=list)
    tables: list[Table] = field(default_factory=list)
    figures: list[Figure] = field(default_factory=list)


_CSS = """
body { font-family: sans-serif; max-width: 72em; margin: 2em auto; color: #222; }
table { border-collapse: collapse; margin: 1em 0; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: right; }
th { background: #eee; } caption { caption-side: top; font-weight: bold; text-align: left; }
figure { display: inline-block; margin: 0.5em; } img { max-width: 34em; }
"""

_SCRIPT = """
window.addEventListener('load', function () {
  var imgs = document.images, ok = 0;
  for (var i = 0; i < imgs.length; i++) { if (imgs[i].complete && imgs[i].naturalWidth > 0) ok++; }
  document.body.setAttribute('data-images-loaded', ok + '/' + imgs.length);
});
"""


class Report:
    """Builds ``DIR/index.html`` with figures copied into ``DIR/figures``."""

    def __init__(self, title: str) -> None:
        self.title = title
        self.sections: list[Section] = []

    def add(self, section: Section) -> Section:
        self.sections.append(section)
        return section

    def write(self, out_dir: str | os.PathLike[str]) -> Path:
        """Write the page; returns the path of ``index.html``."""
        out = Path(out_dir)
        figs = out / "figures"
        figs.mkdir(parents=True, exist_ok=True)
        parts = [
            "<!DOCTYPE html>",
            '<html lang="en"><head><meta charset="utf-8">',
            f"<title>{html.escape(self.title)}</title>",
            f"<style>{_CSS}</style><script>{_SCRIPT}</script></head>",
            '<body data-images-loaded="pending">',
            f"<h1>{html.escape(self.title)}</h1>",
        ]
        for s_index, section in enumerate(self.sections):
            parts.append(f"<section><h2>{html.escape(section.title)}</h2>")
            parts.extend(f"<p>{html.escape(p)}</p>" for p in section.paragraphs)
            for table in section.tables:
                parts.append("<table>")
                if table.caption:
                    parts.append(f"<caption>{html.escape(table.caption)}</caption>")
                parts.append(
                    "<tr>" + "".join(f"<th>{html.escape(str(h))}</th>" for h in table.header)
                )
                for row in table.rows:
                    cells = "".join(f"<td>{html.escape(_fmt(c))}</td>" for c in row)
                    parts.append(f"<tr>{cells}</tr>")
                parts.append("</table>")
            for f_index, fig in enumerate(section.figures):
                src = Path(fig.path)
                if not src.is_file():
                    raise FileNotFoundError(f"report figure '{src}' does not exist")
                name = f"s{s_index:02d}_f{f_index:02d}_{src.name}"
                if src.resolve() != (figs / name).resolve():
                    shutil.copyfile(src, figs / name)
                cap = html.escape(fig.caption)
                parts.append(
                    f'<figure><img src="figures/{html.escape(name)}" alt="{cap}">'
                    f"<figcaption>{cap}</figcaption></figure>"
                )
            parts.append("</section>")
        parts.append("</body></html>")
        index = out / "index.html"
        index.write_text("\n".join(parts), encoding="utf-8")
        return index


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)
