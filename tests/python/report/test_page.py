"""The HTML page writer (python/hapticrig/report/page.py), opened in a real browser."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402

from hapticrig.report.page import Figure, Report, Section, Table  # noqa: E402

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def dump_dom(index: Path) -> str:
    """Load the page in headless Chromium and return the DOM after the load event."""
    assert CHROMIUM, "chromium is installed by the README's first command"
    with tempfile.TemporaryDirectory() as profile:
        cmd = [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={profile}",
            "--virtual-time-budget=3000",
            "--dump-dom",
            index.as_uri(),
        ]
        # The browser only checks the page: when the suite runs against the ASan build
        # (.ci/sanitize preloads libasan into Python), it must not inherit the preload.
        env = {k: v for k, v in os.environ.items() if k != "LD_PRELOAD"}
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=True, env=env)
    return done.stdout


def _png(path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(3, 2))
    ax.plot([0, 1], [0, 1])
    fig.savefig(path)
    plt.close(fig)
    return path


def test_report_page_loads_every_image_and_table_in_chromium(tmp_path: Path) -> None:
    report = Report("hapticrig test report")
    report.add(
        Section(
            "Identified model",
            paragraphs=["m, b, c with one sigma"],
            tables=[Table(["param", "mean", "std"], [["m", 0.094, 0.004]], caption="Table IV")],
            figures=[Figure(_png(tmp_path / "a.png"), "a line")],
        )
    )
    report.add(Section("Regions", figures=[Figure(_png(tmp_path / "b.png"), "another")]))
    index = report.write(tmp_path / "out")
    dom = dump_dom(index)
    assert 'data-images-loaded="2/2"' in dom
    assert re.search(r"<caption>Table IV</caption>", dom)
    assert "<td>0.094</td>" in dom


def test_missing_figure_and_ragged_table_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="row 0 has 2 cells, the header has 3"):
        Table(["a", "b", "c"], [[1, 2]], caption="t")
    report = Report("r")
    report.add(Section("s", figures=[Figure(tmp_path / "nope.png", "x")]))
    with pytest.raises(FileNotFoundError, match="nope.png' does not exist"):
        report.write(tmp_path / "out")
