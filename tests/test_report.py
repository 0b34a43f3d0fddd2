"""The survey report, rendered in headless Chromium: every figure loads, the tables hold the summary's numbers."""
import json
import math
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest
from typer.testing import CliRunner

from crustflow import pipeline
from crustflow.products.summary import process_cruise
from crustflow.cli import app
from tests.conftest import fresh_store

pytestmark = pytest.mark.timeout(1200)


def chromium() -> str:
    """Debian's chromium, installed here when missing (the test set-up the issue asks for)."""
    found = shutil.which("chromium")
    if not found:
        subprocess.run(["apt-get", "update", "-qq"], check=True, timeout=600, capture_output=True)
        subprocess.run(["apt-get", "install", "-y", "-qq", "--no-install-recommends", "chromium"], check=True,
                       timeout=900, capture_output=True, env={"DEBIAN_FRONTEND": "noninteractive", "PATH": "/usr/bin:/bin:/usr/sbin:/sbin"})
        found = shutil.which("chromium")
    assert found, "chromium is not installed and could not be installed"
    return found


def _headless(browser: str, profile: Path, *args: str) -> subprocess.CompletedProcess:
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
             "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic",
             f"--user-data-dir={profile}", "--virtual-time-budget=10000"]
    return subprocess.run([browser, *flags, *args], capture_output=True, text=True, timeout=180)


class _Cells(HTMLParser):
    """The ``data-key`` cells of the page and the figure check's attributes."""

    def __init__(self):
        super().__init__()
        self.cells: dict[str, tuple[str, int]] = {}
        self.check: dict[str, str] = {}
        self._open: tuple[str, int] | None = None
        self._text = ""

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if attrs.get("id") == "figure-check":
            self.check = attrs
        if "data-key" in attrs:
            self._open, self._text = (attrs["data-key"], int(attrs["data-digits"])), ""

    def handle_data(self, data):
        if self._open:
            self._text += data

    def handle_endtag(self, tag):
        if self._open and tag in ("td", "span"):
            self.cells[self._open[0]] = (self._text.strip(), self._open[1])
            self._open = None


def _lookup(facts, key: str):
    for part in key.split("."):
        facts = facts[int(part)] if isinstance(facts, list) else facts[part]
    return facts


@pytest.fixture(scope="module")
def report(sim_cruise, sim_model, tmp_path_factory):
    root = tmp_path_factory.mktemp("report")
    store, _ = fresh_store(sim_cruise, root, "r")
    process_cruise(store, model=str(sim_model))
    result = CliRunner().invoke(app, ["report", "--store", str(store.path), "--out", str(root / "out")])
    assert result.exit_code == 0, result.output
    summary = CliRunner().invoke(app, ["summary", "--store", str(store.path), "--json"])
    return root / "out" / "report.html", json.loads(summary.output), root


def test_the_report_renders_with_every_figure_and_the_summary_numbers(report):
    page, facts, root = report
    browser = chromium()
    dom = _headless(browser, root / "profile-dom", "--dump-dom", page.as_uri())
    assert dom.returncode == 0, dom.stderr[-2000:]
    parsed = _Cells()
    parsed.feed(dom.stdout)
    images = int(parsed.check["data-images"])
    assert images >= 7 and parsed.check["data-broken"] == "0", parsed.check    # every figure loaded
    assert len(parsed.cells) > 40
    for key, (text, digits) in parsed.cells.items():
        value = _lookup(facts, key)
        if value is None or (isinstance(value, float) and not math.isfinite(value)):
            expected = "–"
        else:
            expected = f"{int(value):,}" if isinstance(value, int) else f"{value:,.{digits}f}"
        assert text == expected, (key, text, expected)
    for key in ("mass_t.value", "mass_t.uncertainty", "area_m2.mean", "cover_pct.mean", "thickness_mm.mean",
                "transects.0.mass_kg_m2_mean", "samples.0.n"):
        assert key in parsed.cells
    shot = root / "report.png"
    taken = _headless(browser, root / "profile-shot", f"--screenshot={shot}", "--window-size=1300,5000", page.as_uri())
    assert taken.returncode == 0 and shot.stat().st_size > 50_000, taken.stderr[-2000:]


def test_the_report_is_self_contained_and_its_figures_stand_alone(report):
    page, _, _ = report
    text = page.read_text()
    assert not re.search(r"(src|href)=\"(https?:)?//", text)              # nothing from the network
    sources = re.findall(r'<img src="([^"]+)"', text)
    from PIL import Image

    for src in sources:
        path = page.parent / src
        assert path.exists()
        with Image.open(path) as image:                                   # print resolution: 300 dpi
            assert round(image.info["dpi"][0]) == 300 and image.size[0] >= 1500
    for title in ("Cruise estimate (thesis Table 4.3)", "Transects (thesis Table 4.4)", "Section gallery",
                  "Classifier", "Provenance", "Validation against physical samples"):
        assert title in text
