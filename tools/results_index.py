"""Write results/INDEX.md from results/index.yaml (see stratxplore.experiments.index)."""

from pathlib import Path

from stratxplore.data.io import atomic_write
from stratxplore.experiments.index import load_index, render_index

RESULTS = Path(__file__).resolve().parents[1] / "results"

if __name__ == "__main__":
    text = render_index(load_index(RESULTS / "index.yaml"))
    atomic_write(RESULTS / "INDEX.md", lambda f: f.write(text))
    print(f"wrote {RESULTS / 'INDEX.md'}")
