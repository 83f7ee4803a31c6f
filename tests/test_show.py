"""Pictures of episodes and the HTML report."""

import json
import re
import struct

import pytest

from conftest import make_graph
from stratxplore.cli.main import main
from stratxplore.experiments.report import markdown_to_html
from stratxplore.experiments.show import PANEL_INCHES, floors


def png_size(path):
    with open(path, "rb") as f:
        head = f.read(24)
    assert head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR"
    return struct.unpack(">II", head[16:24])


def test_floors_split_where_the_floor_height_jumps():
    graph = make_graph([(0, 0, 0), (1, 0, 0.3), (2, 0, 3.0), (3, 0, 3.2), (4, 0, 6.5)], [(0, 1), (1, 2), (2, 3)])
    assert floors(graph).tolist() == [0, 0, 1, 1, 2]


def test_show_writes_a_png_of_the_expected_size(tmp_path, val_seen, graphs):
    ep = val_seen[0]
    graph = graphs[ep.scan]
    wrong = graph.ids[int(graph.neighbours[graph.node(ep.start)][0])]
    record = {"instr_id": ep.instr_id, "trajectory": [[ep.start, 0, 0], [wrong, 0, 0], [ep.start, 0, 0]],
              "recovery": [{"step": 1, "target": ep.path[1], "route": [ep.start],
                            "frontiers": [{"node": ep.path[1], "score": 0.7, "action": 0.5, "recency": 1,
                                           "novelty": 1, "alignment": 0}]}],
              "kidnap": {"step": 1, "from": wrong, "to": ep.start, "scenario": "visited", "seed": 0}}
    pred = tmp_path / "pred.json"
    pred.write_text(json.dumps([record]))
    png = tmp_path / "episode.png"
    assert main(["show", "--split", "val_seen", "--instr-id", ep.instr_id, "--pred", str(pred), "--png",
                 str(png)]) == 0
    width, height = png_size(png)
    level = floors(graph)
    shown = len({int(level[graph.node(v)]) for v in ep.path + (wrong,)})
    assert width == int(PANEL_INCHES * 100) * shown and 400 <= height <= 1200
    assert main(["show", "--split", "val_seen", "--instr-id", "nope", "--pred", str(pred)]) == 1


def test_markdown_tables_become_html():
    page = markdown_to_html("### A title\n\nSome `code` and **bold**.\n\n| a | b |\n|---|---:|\n| 1 | <2> |\n")
    assert "<h4>A title</h4>" in page and "<code>code</code>" in page and "<b>bold</b>" in page
    assert "<th>a</th><th>b</th>" in page and "<td>&lt;2&gt;</td>" in page and "---" not in page


def test_code_blocks_lists_and_wrapped_paragraphs_in_the_report():
    # results/README.md holds a ```bash block whose "# ..." comments once became headings, and its hard-wrapped
    # paragraphs became one paragraph per line.
    text = ("Run this:\n\n```bash\n# 1. train\nstratxplore train --out runs/x  # <fast>\n```\n\n"
            "A paragraph wrapped\nover two lines.\n\n- first item\n  continued\n- second\n")
    page = markdown_to_html(text)
    assert "<h2>" not in page
    assert "<pre><code># 1. train\nstratxplore train --out runs/x  # &lt;fast&gt;</code></pre>" in page
    assert "<p>A paragraph wrapped over two lines.</p>" in page
    assert "<ul><li>first item continued</li><li>second</li></ul>" in page


@pytest.mark.slow
def test_the_report_links_only_to_files_it_wrote(tmp_path, val_seen, graphs):
    episodes = val_seen[:6]
    results = tmp_path / "results"
    (results / "default").mkdir(parents=True)
    (results / "x").mkdir()
    (results / "x" / "table.md").write_text("| agent | SR |\n|---|---:|\n| x | 1 |\n")
    planner = [{"instr_id": ep.instr_id, "trajectory": [[ep.start, 0, 0]]} for ep in episodes]
    wrapped = [{"instr_id": ep.instr_id, "trajectory": [[v, 0, 0] for v in ep.path], "recovery": [
        {"step": 0, "target": ep.path[1], "route": [ep.path[1]], "frontiers": []}]} for ep in episodes[:3]]
    wrapped += planner[3:]
    (results / "default" / "neural_val_seen.json").write_text(json.dumps(planner))
    (results / "default" / "stratxplore_val_seen.json").write_text(json.dumps(wrapped))
    out = tmp_path / "report"
    assert main(["report", "--split", "val_seen", "--results", str(results), "--out", str(out),
                 "--per-category", "2"]) == 0
    page = (out / "index.html").read_text()
    links = re.findall(r'(?:href|src)="([^"]+)"', page)
    assert links and all((out / link).is_file() for link in links)
    assert {png_size(out / link)[0] for link in links} <= {800, 1600, 2400}
    assert "recovery helped (3 episodes; 2 shown)" in page and "failure (3 episodes; 2 shown)" in page
    assert "kidnapped (0 episodes; 0 shown)" in page
