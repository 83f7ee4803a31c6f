"""A static HTML page (no server) with the result tables and pictures of sample episodes per category: success,
failure, recovery helped, recovery hurt, kidnapped."""

import html
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..data.io import atomic_write
from ..data.r2r import Episode
from ..env.graph import NavGraph
from ..eval.evaluate import evaluate, load_predictions
from .show import check_annotations, draw_episode

CATEGORIES = ("success", "failure", "recovery helped", "recovery hurt", "kidnapped")


def markdown_to_html(text: str) -> str:
    """The Markdown the studies and results/README.md hold: headings, pipe tables, fenced code, "- " lists,
    paragraphs (hard-wrapped lines joined), `code` and **bold**."""
    out, block, kind = [], [], None  # the lines of the open block and its kind: table, code, list, paragraph

    def flush():
        if kind is not None and (block or kind == "code"):
            out.append(_block_html(kind, block))
        block.clear()

    for line in text.splitlines():
        stripped = line.strip()
        fence = stripped.startswith("```")
        if kind == "code" and not fence:
            block.append(line)
            continue
        heading = re.match(r"(#{1,4}) (.*)", line)
        if fence or not stripped or heading:  # a block ends (a fence opens or closes one)
            flush()
            kind = "code" if fence and kind != "code" else None
            if heading:
                level = len(heading.group(1)) + 1
                out.append(f"<h{level}>{_inline(heading.group(2))}</h{level}>")
            continue
        new_kind = _line_kind(line, kind)
        if new_kind == "continuation":  # of a list item
            block[-1] += " " + stripped
            continue
        if new_kind != kind:
            flush()
            kind = new_kind
        block.append(stripped[2:] if new_kind == "list" else stripped)
    flush()
    return "\n".join(out)


def _line_kind(line: str, kind: str | None) -> str:
    stripped = line.strip()
    if stripped.startswith("|"):
        return "table"
    if stripped.startswith("- "):
        return "list"
    if kind == "list" and line.startswith("  "):
        return "continuation"
    return "paragraph"


def _inline(s: str) -> str:
    s = html.escape(s)
    s = re.sub(r"`([^`]+)`", r"<code>\1</code>", s)
    return re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", s)


def _block_html(kind: str, block: list[str]) -> str:
    """One block's HTML: a table (its separator row left out, the first row the header), code, a list or a
    paragraph."""
    if kind == "table":
        rows = [[c.strip() for c in line.strip().strip("|").split("|")] for line in block
                if not re.fullmatch(r"\|[\s:|-]+\|", line.strip())]
        return "<table>" + "".join(
            "<tr>" + "".join(f"<{'th' if i == 0 else 'td'}>{_inline(c)}</{'th' if i == 0 else 'td'}>"
                             for c in row) + "</tr>" for i, row in enumerate(rows)) + "</table>"
    if kind == "code":
        return "<pre><code>" + html.escape("\n".join(block)) + "</code></pre>"
    if kind == "list":
        return "<ul>" + "".join(f"<li>{_inline(item)}</li>" for item in block) + "</ul>"
    return f"<p>{_inline(' '.join(block))}</p>"


def load_checked(path: str | os.PathLike, episodes: Sequence[Episode], graphs: Mapping[str, NavGraph]) -> list[dict]:
    """A predictions file's records, every trajectory and its ``recovery`` and ``kidnap`` fields checked before
    any picture is drawn (a DataError naming the file, the record and the field)."""
    records = load_predictions(path)
    evaluate(records, episodes, graphs, where=str(path), allow_jumps=True)
    scans = {ep.instr_id: ep.scan for ep in episodes}
    for record in records:
        check_annotations(record, graphs[scans[record["instr_id"]]], str(path))
    return records


def categorise(episodes: Sequence[Episode], graphs: Mapping[str, NavGraph], planner: list[dict],
               wrapped: list[dict], kidnapped: list[dict] | None = None) -> dict[str, list[dict]]:
    """Records per category: ``wrapped`` (stratxplore) successes and failures, where it succeeded and the planner
    alone did not (helped) or the reverse (hurt), and kidnapped episodes."""
    sr_planner = dict(zip(*_sr(planner, episodes, graphs)))
    ids, sr = _sr(wrapped, episodes, graphs)
    by_id = {r["instr_id"]: r for r in wrapped}
    out = {c: [] for c in CATEGORIES}
    for iid, s in zip(ids, sr):
        out["success" if s else "failure"].append(by_id[iid])
        # Where the outcome differs; with a recovery record (``run`` writes one), only where the switch fired.
        if iid in sr_planner and s != sr_planner[iid] and by_id[iid].get("recovery", True):
            out["recovery helped" if s else "recovery hurt"].append(by_id[iid])
    out["kidnapped"] = [r for r in kidnapped or [] if "kidnap" in r]
    return out


def _sr(records, episodes, graphs):
    report = evaluate(records, episodes, graphs, allow_jumps=True)
    return report.instr_ids, report.metrics["sr"]


def write_report(out: str | os.PathLike, tables: Mapping[str, str], episodes: Sequence[Episode],
                 graphs: Mapping[str, NavGraph], categories: Mapping[str, list[dict]], per_category: int = 3,
                 seed: int = 0) -> Path:
    """``out``/index.html and ``out``/img/*.png; ``tables``: title -> Markdown text."""
    out = Path(out)
    by_id = {ep.instr_id: ep for ep in episodes}
    rng = np.random.default_rng(seed)
    body = ["<h1>stratxplore results</h1>"]
    for title, text in tables.items():
        body += [f"<h2>{html.escape(title)}</h2>", markdown_to_html(text)]
    body.append("<h2>Episodes</h2>")
    for category in CATEGORIES:
        records = categories.get(category, [])
        body.append(f"<h3>{html.escape(category)} ({len(records)} episodes; {min(per_category, len(records))} "
                    "shown)</h3>")
        picks = rng.choice(len(records), size=min(per_category, len(records)), replace=False) if records else []
        for k in sorted(int(i) for i in picks):
            record = records[k]
            name = f"img/{category.replace(' ', '_')}_{record['instr_id']}.png"
            metrics = draw_episode(by_id[record["instr_id"]], record, graphs, out / name)
            body.append(f'<figure><a href="{name}"><img src="{name}" width="800"></a><figcaption>'
                        f"{html.escape(record['instr_id'])}: SR {metrics['sr']:.0f}, SPL {metrics['spl']:.2f}, "
                        f"NE {metrics['ne']:.2f} m</figcaption></figure>")
    page = ("<!doctype html><html><head><meta charset='utf-8'><title>stratxplore results</title><style>"
            "body{font-family:sans-serif;max-width:1100px;margin:auto}table{border-collapse:collapse;font-size:12px}"
            "td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}th{background:#f3f3f3}"
            "td:first-child,th:first-child{text-align:left}"
            "figure{display:inline-block;margin:8px}figcaption{font-size:12px}</style></head><body>\n"
            + "\n".join(body) + "\n</body></html>\n")
    atomic_write(out / "index.html", lambda f: f.write(page))
    return out / "index.html"
