"""`stratxplore report`'s page as a reader sees it: rendered by headless Chromium, every picture decoded and drawn,
every table of the results drawn with its rows. Debian's `chromium` package gives the browser (.ci/run installs it)."""

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from stratxplore.cli import main

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

# Loads the page in a frame and, once it and its pictures have loaded, writes what the browser made of them.
PROBE = """<!doctype html><html><body><iframe id="page" src="index.html" width="1200" height="900"></iframe>
<script>
document.getElementById("page").onload = function () {
  const d = this.contentDocument;
  const drawn = (e) => e.getBoundingClientRect().width > 0 && e.getBoundingClientRect().height > 0;
  const images = [...d.images].map((i) => ({src: i.getAttribute("src"), loaded: i.complete && i.naturalWidth > 0,
                                            drawn: drawn(i)}));
  const tables = [...d.querySelectorAll("table")].map((t) => ({rows: t.rows.length, drawn: drawn(t)}));
  const out = document.createElement("pre");
  out.id = "result";
  out.textContent = JSON.stringify({images, tables, title: d.title});
  document.body.appendChild(out);
};
</script></body></html>
"""


def in_browser(page: Path) -> dict:
    """What headless Chromium shows of ``page``: its pictures (loaded, drawn) and tables (rows, drawn)."""
    probe = page.with_name("probe.html")
    probe.write_text(PROBE)
    dom = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--allow-file-access-from-files",
                          "--virtual-time-budget=20000", "--dump-dom", probe.as_uri()],
                         capture_output=True, text=True, timeout=120).stdout
    probe.unlink()
    found = re.search(r'<pre id="result">(.*?)</pre>', dom, re.S)
    assert found, f"the page did not load in the browser: {dom[:500]}"
    return json.loads(found.group(1).replace("&quot;", '"').replace("&amp;", "&"))


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    if CHROMIUM is None:
        if os.environ.get("CI") == "true":
            pytest.fail("chromium is missing: .ci/run installs it (apt-get install chromium)")
        pytest.skip("no chromium here: apt-get install chromium")
    out = tmp_path_factory.mktemp("report")
    assert main(["report", "--split", "val_unseen", "--results", str(ROOT / "results"), "--out", str(out),
                 "--per-category", "1", "--quiet"]) == 0
    return out / "index.html"


def test_every_picture_of_the_report_loads_and_every_table_shows(report):
    shown = in_browser(report)
    assert shown["title"] == "stratxplore results"
    assert len(shown["images"]) >= 4 and all(i["loaded"] and i["drawn"] for i in shown["images"]), shown["images"]
    tables = sum(len(re.findall(r"^\|[-:| ]+\|$", p.read_text(), re.M)) for p in
                 [ROOT / "results" / "INDEX.md", *(ROOT / "results").glob("*/table.md")])
    assert len(shown["tables"]) == tables  # one per Markdown table of the results
    assert all(t["drawn"] and t["rows"] >= 2 for t in shown["tables"])


def test_a_missing_picture_is_seen_as_missing(report, tmp_path):
    copy = tmp_path / "report"
    shutil.copytree(report.parent, copy)
    first = next((copy / "img").glob("*.png"))
    first.unlink()
    broken = [i["src"] for i in in_browser(copy / "index.html")["images"] if not i["loaded"]]
    assert broken == [f"img/{first.name}"]
