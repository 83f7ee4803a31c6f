"""The layers of DESIGN.md section 2 depend one way only, and the lower ones stay free of torch."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "stratxplore"
# train and eval share a level in DESIGN.md; training validates with the evaluator, never the reverse.
ORDER = ["data", "env", "features", "recovery", "model", "agents", "eval", "train", "experiments", "cli"]
# recovery sits beside features: neither imports the other.
PEERS = {("recovery", "features"), ("features", "recovery")}


def layer_imports():
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE).parts
        if len(rel) < 2:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level >= 2 and node.module:
                yield rel[0], node.module.split(".")[0], path.name


def test_imports_point_down():
    for here, there, name in layer_imports():
        if there == here or there not in ORDER:
            continue
        assert (here, there) not in PEERS, f"{here}/{name} imports {there}"
        assert ORDER.index(there) < ORDER.index(here), f"{here}/{name} imports the higher layer {there}"


@pytest.mark.parametrize("module", ["stratxplore.recovery", "stratxplore.env", "stratxplore.data.r4r",
                                    "stratxplore.data.tokenizer", "stratxplore.eval.evaluate"])
def test_lower_layers_do_not_load_torch(module):
    code = f"import sys, {module}; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
