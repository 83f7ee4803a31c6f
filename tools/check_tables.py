"""Rerun the commands of results/index.yaml and check that each writes its table again, byte for byte.

usage: python tools/check_tables.py FOLDER [FOLDER ...]    (e.g. stopping_r4r r2r; --all: every current entry)

Each command runs as listed with its --out moved to a scratch folder (a study without --out is given one), so the
committed folder is never touched; the new table.md is compared with results/FOLDER/table.md. A study that saves what
it chooses beside the checkpoint it ran (calibrate, switch, prior) would rewrite the committed settings: each
checkpoint's settings file is put back as it was after every command, and a command that changed it fails the
check (its table is still compared, and the line says both). A wall-time line (the kidnap study's) is left out of
the comparison, and the line says so. A table a pipeline writes (``stratxplore pipeline FILE``) is named and not
rerun. Exit status 1 when a table differs (its first differing line is printed), a
command fails or it changed a settings file. Some commands take minutes (INDEX.md).
"""

import argparse
import difflib
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from stratxplore.experiments.index import load_index

RESULTS = Path(__file__).resolve().parents[1] / "results"


def rerun(command: str, out: Path) -> list[str]:
    """The command's argv with its output folder moved to ``out``."""
    argv = shlex.split(command)
    if "--out" in argv:
        argv[argv.index("--out") + 1] = str(out)
    else:
        argv += ["--out", str(out)]
    return [sys.executable, "-m", "stratxplore.cli", *argv[1:], "--quiet"]


TIMING = b"Wall time"  # a line that reports how long the study took: no rerun writes it again


def _untimed(table: bytes) -> list[bytes]:
    return [line for line in table.splitlines() if not line.startswith(TIMING)]


def check(folder: str, command: str, scratch: Path) -> tuple[bool, str]:
    """(the table came out the same, what to print)."""
    out = scratch / folder
    start = time.time()
    settings = {p: p.read_bytes() for p in (RESULTS / "checkpoints").glob("*.settings.json")}
    try:
        done = subprocess.run(rerun(command, out), cwd=RESULTS.parent, capture_output=True, text=True)
    finally:
        changed = [p.name for p, text in settings.items() if not p.is_file() or p.read_bytes() != text]
        for p, text in settings.items():
            p.write_bytes(text)
    took = f"{time.time() - start:.0f} s"
    if done.returncode != 0:
        return False, f"{folder}: the command failed ({took}): {done.stderr.strip().splitlines()[-1:]}"
    rewrote = f"; it rewrote {', '.join(changed)} (put back as committed)" if changed else ""
    committed, written = (RESULTS / folder / "table.md").read_bytes(), (out / "table.md").read_bytes()
    if committed == written:
        return not changed, f"{folder}: the same, byte for byte ({took}){rewrote}"
    if _untimed(committed) == _untimed(written):
        return not changed, f"{folder}: the same, byte for byte, but for its wall-time line ({took}){rewrote}"
    first = next((line for line in difflib.unified_diff([x.decode() for x in _untimed(committed)],
                                                        [x.decode() for x in _untimed(written)], "committed",
                                                        "written", lineterm="", n=0)
                  if line[:1] in "+-" and not line.startswith(("+++", "---"))), "(line endings only)")
    return False, f"{folder}: differs ({took}){rewrote}; first change: {first[:200]}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", nargs="*", help="results/ folders whose index entry has a command")
    parser.add_argument("--all", action="store_true", help="every current entry with a command")
    parser.add_argument("--keep", type=Path, metavar="DIR", help="write the reruns' folders here, to read them after "
                                                               "(default: a scratch folder, removed)")
    args = parser.parse_args(argv)
    entries = {e.folder: e for e in load_index(RESULTS / "index.yaml")}
    folders = [f for f, e in entries.items() if e.command and e.status == "current"] if args.all else args.folders
    unknown = [f for f in folders if f not in entries or not entries[f].command]
    if not folders or unknown:
        parser.error(f"name folders of results/index.yaml that have a command (not {unknown or 'none'})")
    ok = True
    with tempfile.TemporaryDirectory() as scratch:
        for folder in folders:
            if shlex.split(entries[folder].command)[1] == "pipeline":
                print(f"{folder}: not checked: a pipeline writes it (hours; its rerun copies the table of its run "
                      "folder again)", flush=True)
                continue
            same, line = check(folder, entries[folder].command, args.keep or Path(scratch))
            print(line, flush=True)
            ok &= same
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
