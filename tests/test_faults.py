"""Faults a careless or hostile user meets, by class: two writers on one output, a full disk, untrusted values in
files, and options out of range. Each ends in one line naming the option, the file or the field, before any work
that the fault would spoil, and nothing already written is lost."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from stratxplore.cli import main
from stratxplore.data.errors import DataError
from stratxplore.data.io import exclusive, lock_path, write_json_atomic
from stratxplore.features.store import FeatureStore, partial_path, write_view_features
from stratxplore.recovery import RecoveryConfig, ScoreConfig

ROOT = Path(__file__).resolve().parents[1]
CHECKPOINT = ROOT / "results" / "checkpoints" / "default.weights.pt"
ENV = {**os.environ, "PYTHONPATH": str(ROOT / "src")}


def _cli(*argv, timeout=120):
    """The real command in a process of its own: (exit code, stdout, stderr)."""
    done = subprocess.run([sys.executable, "-m", "stratxplore.cli", *map(str, argv)], capture_output=True, text=True,
                          env=ENV, timeout=timeout, cwd=ROOT)
    return done.returncode, done.stdout, done.stderr


def _one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


# -- Two writers on one output ------------------------------------------------------------------------------------

HOLD = """
import sys, time
from stratxplore.data.io import exclusive
with exclusive(sys.argv[1]):
    print("holding", flush=True)
    time.sleep(float(sys.argv[2]))
"""


def _holder(path: Path, seconds: float = 60.0) -> subprocess.Popen:
    """Another process writing ``path``, as a stratxplore command would: it holds the lock until killed."""
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(path), str(seconds)], stdout=subprocess.PIPE, text=True,
                            env=ENV)
    assert proc.stdout.readline().strip() == "holding"
    return proc


@pytest.mark.parametrize("command", [
    ["run", "--agent", "shortest", "--split", "val_seen", "--episodes", "3", "--out", "{out}"],
    ["train", "--config", "configs/tiny.yaml", "--out", "{out}", "--set", "train_episodes=4", "validation.episodes=4"],
    ["study", "r2r", "--agents", "shortest", "--splits", "val_seen", "--episodes", "3", "--out", "{out}"],
    ["features", "build", "--embedding", "glove", "--out", "{out}"],
], ids=["run", "train", "study", "features"])
@pytest.mark.slow
def test_a_second_writer_of_an_output_stops_at_once_naming_the_first(tmp_path, command):
    out = tmp_path / "out"
    holder = _holder(out)
    try:
        started = time.perf_counter()
        code, _, err = _cli(*[a.format(out=out) for a in command], "--quiet")
        line = _one_line(err)
        assert code == 1 and f"{out}: is being written by pid {holder.pid}" in line, line
        assert time.perf_counter() - started < 30  # before any work
        assert not out.exists()
    finally:
        holder.kill()
        holder.wait()
    # Once the other writer is gone, the output is free.
    with exclusive(out):
        assert lock_path(out).is_file()
    assert not lock_path(out).exists()


SLOW_BUILD = """
import sys, time
import numpy as np
from stratxplore.features.store import write_view_features

def compute(key):
    if key.endswith("000"):
        print("writing", flush=True)
    time.sleep(0.01)
    return np.full((36, 8), float(key[-3:]), np.float32)

write_view_features(sys.argv[1], [f"scan_vp{i:03d}" for i in range(150)], compute, attrs={"dim": 8}, flush_every=40)
"""


def test_two_feature_builds_at_once_leave_one_whole_store(tmp_path):
    out = tmp_path / "views.h5"
    first = subprocess.Popen([sys.executable, "-c", SLOW_BUILD, str(out)], stdout=subprocess.PIPE, text=True,
                             stderr=subprocess.PIPE, env=ENV)
    assert first.stdout.readline().strip() == "writing"
    second = subprocess.run([sys.executable, "-c", SLOW_BUILD, str(out)], capture_output=True, text=True, env=ENV)
    assert second.returncode == 1 and "DataError" in second.stderr and f"pid {first.pid}" in second.stderr
    assert first.wait(timeout=60) == 0, first.stderr.read()
    with h5py.File(out, "r") as f:  # the first build's store, whole
        assert len(f) == 150 and float(f["scan_vp149"][0, 0]) == 149.0


def test_two_runs_saving_the_text_cache_keep_both_runs_encodings(tmp_path):
    from stratxplore.model.text_encoder import TextEncoder

    cache = tmp_path / "text.npz"
    script = ("import sys, torch\nfrom stratxplore.model.text_encoder import TextEncoder\n"
              "from stratxplore.model.config import ModelConfig\n"
              "enc = TextEncoder.__new__(TextEncoder)\nenc._cache, enc._saved = {}, 0\n"
              "for i in range(int(sys.argv[2]), int(sys.argv[2]) + 50):\n"
              "    enc._cache[f'k{i}'] = torch.full((3, 2), float(i))\n"
              "enc.save_cache(sys.argv[1])\n")
    procs = [subprocess.Popen([sys.executable, "-c", script, str(cache), str(start)], env=ENV) for start in (0, 50)]
    assert [p.wait(timeout=60) for p in procs] == [0, 0]
    merged = TextEncoder.__new__(TextEncoder)
    merged._cache, merged._saved = {}, 0
    assert merged.load_cache(cache) == 100


# -- A full disk ---------------------------------------------------------------------------------------------------

@pytest.fixture
def small_disk(tmp_path):
    """A 4 MiB tmpfs; skipped where this process may not mount one (not root, no mount namespace)."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    made = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(mnt)], capture_output=True)
    if made.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here ({made.stderr.decode().strip()}): the full-disk checks need one")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], check=False)


def _fill(folder: Path, leave: int) -> None:
    """Fill ``folder``'s disk but ``leave`` bytes."""
    import shutil

    free = shutil.disk_usage(folder).free
    with open(folder / "ballast", "wb") as f:
        f.write(b"\0" * max(0, free - leave))


FULL_BUILD = """
import sys
import numpy as np
from stratxplore.features.store import write_view_features
write_view_features(sys.argv[1], [f"scan_vp{i:03d}" for i in range(int(sys.argv[2]))],
                    lambda key: np.full((36, 64), float(key[-3:]), np.float32), attrs={"dim": 64}, flush_every=20)
"""


def test_a_build_onto_a_full_disk_stops_in_one_line_and_continues_once_there_is_room(small_disk):
    out = small_disk / "views.h5"
    _fill(small_disk, 400_000)
    done = subprocess.run([sys.executable, "-c", FULL_BUILD, str(out), "100"], capture_output=True, text=True, env=ENV)
    assert done.returncode == 1, done.stderr  # not a crash (it was SIGSEGV, after thousands of HDF5 errors)
    assert "no room on its disk" in done.stderr and str(out) in done.stderr
    assert done.stderr.count("No space left") == 0
    (small_disk / "ballast").unlink()
    done = subprocess.run([sys.executable, "-c", FULL_BUILD, str(out), "100"], capture_output=True, text=True, env=ENV)
    assert done.returncode == 0, done.stderr
    store = FeatureStore(out)
    assert len(store) == 100 and float(store["scan_vp099"][0, 0]) == 99.0


def test_an_unreadable_partial_store_is_started_anew(tmp_path):
    out = tmp_path / "views.h5"
    partial = partial_path(out)
    keys = [f"scan_vp{i:03d}" for i in range(60)]
    with h5py.File(partial, "w") as f:
        for k in keys[:50]:
            f.create_dataset(k, data=np.ones((36, 16), np.float32))
    os.truncate(partial, 20_000)  # what a full disk left: its index points past the end ("addr overflow")
    Path(str(partial) + ".done").write_text(json.dumps(keys[:50]))
    assert write_view_features(out, keys, lambda k: np.ones((36, 16), np.float32), attrs={"dim": 16}) == 60
    assert len(FeatureStore(out)) == 60


@pytest.mark.parametrize("command", [
    ["run", "--agent", "shortest", "--split", "val_seen", "--out", "{disk}/p.json"],
    ["data", "r4r", "--split", "val_seen", "--out", "{disk}/r4r.json"],
], ids=["run", "r4r"])
@pytest.mark.slow
def test_a_command_writing_onto_a_full_disk_says_so_in_one_line_and_keeps_the_old_file(small_disk, command):
    argv = [a.format(disk=small_disk) for a in command]
    target = Path(argv[-1])
    target.write_text("[]")
    _fill(small_disk, 4096)
    code, _, err = _cli(*argv, "--quiet")
    line = _one_line(err)
    assert code == 1 and str(target) in line and "No space left on device" in line, line
    assert target.read_text() == "[]"  # the file it would have replaced is as it was
    assert sorted(p.name for p in small_disk.iterdir()) == sorted(["ballast", target.name])  # no temp file left


@pytest.mark.slow
def test_training_onto_a_full_disk_stops_in_one_line_naming_the_checkpoint(small_disk):
    _fill(small_disk, 200_000)
    code, _, err = _cli("train", "--config", "configs/tiny.yaml", "--out", small_disk / "run", "--set",
                        "train_episodes=32", "validation.episodes=4", "runtime.checkpoint_every=1", "--quiet",
                        timeout=300)
    line = _one_line(err)
    assert code == 1 and f"{small_disk / 'run'}/" in line and "No space left on device" in line, line


def test_a_checkpoint_onto_a_full_disk_is_one_line_naming_it(small_disk):
    from stratxplore.data.io import atomic_write

    _fill(small_disk, 4096)
    with pytest.raises(DataError, match=r"w.pt: cannot be written \(No space left on device\)"):
        atomic_write(small_disk / "w.pt", lambda f: torch.save({"w": torch.zeros(100_000)}, f), binary=True)


# -- Untrusted values -------------------------------------------------------------------------------------------------

def _copy_checkpoint(tmp_path, **changes) -> Path:
    """The committed checkpoint with ``changes`` applied: weights (name -> tensor) and side files (kind -> text)."""
    state = torch.load(CHECKPOINT, weights_only=True)
    for name, tensor in changes.pop("weights", {}).items():
        state["model"][name] = tensor
    path = tmp_path / "c.weights.pt"
    torch.save(state, path)
    for name, text in changes.items():  # c.settings.json, or a section's own file from before it
        (tmp_path / f"c.{name}.json").write_text(text)
    return path


@pytest.mark.slow
def test_a_nan_weight_is_refused_by_every_command_that_reads_it(tmp_path):
    state = torch.load(CHECKPOINT, weights_only=True)
    name = next(k for k, v in state["model"].items() if v.is_floating_point())
    bad = state["model"][name].clone()
    bad.view(-1)[0] = float("nan")
    path = _copy_checkpoint(tmp_path, weights={name: bad})
    for argv in (["run", "--agent", "neural", "--checkpoint", path, "--split", "val_seen", "--out", tmp_path / "p"],
                 ["average", path, CHECKPOINT, "--out", tmp_path / "avg.pt"]):
        code, _, err = _cli(*argv, "--quiet")
        line = _one_line(err)
        assert code == 1 and f"{path}: weight {name}: non-finite values" in line, line
    assert not (tmp_path / "avg.pt").exists() and not (tmp_path / "p").exists()


@pytest.mark.parametrize("kind, settings, named", [
    ("policy", {"opening_prior": 1e39}, "finite as float32"),
    ("policy", {"opening_prior": -1.0}, "c.policy.json"),  # a checkpoint's file of one section, before the one file
    ("recovery", {"free_routes": 7}, "free_routes must be true or false"),
    ("recovery", {"confidence_threshold": True}, "confidence_threshold must be a number"),
    ("recovery", {"cooldown": float("nan")}, "cooldown must be a whole number"),
    ("recovery", {"cooldown": "3"}, "cooldown must be a whole number"),
    ("recovery", {"frontier_choice": "learned", "frontier_weights": [float("nan")] * 8}, "frontier_weights must be"),
])
@pytest.mark.slow
def test_settings_beside_a_checkpoint_are_checked_by_type_and_range_when_read(tmp_path, kind, settings, named):
    legacy = named.endswith(".json")
    path = _copy_checkpoint(tmp_path, **({kind: json.dumps({kind: settings})} if legacy
                                         else {"settings": json.dumps({kind: {"settings": settings}})}))
    code, _, err = _cli("run", "--agent", "stratxplore", "--checkpoint", path, "--split", "val_seen", "--episodes",
                        "2", "--out", tmp_path / "p.json", "--quiet")
    line = _one_line(err)
    assert code == 1 and ("c.policy.json" if legacy else "c.settings.json") in line and named in line, line


def test_every_typed_field_refuses_values_of_another_type():
    for field, value in (("free_routes", 7), ("confidence_threshold", True), ("cooldown", math.nan),
                         ("frontier_weights", (1e39,) * 8), ("switch_candidates", "some")):
        with pytest.raises(ValueError, match=field):
            RecoveryConfig(**{field: value})
    with pytest.raises(ValueError, match="scores.gamma"):
        ScoreConfig(gamma="abc")
    assert RecoveryConfig(frontier_weights=[1] * 8).frontier_weights == (1.0,) * 8  # JSON's ints are numbers


def test_features_beyond_float32_are_refused_naming_the_key(tmp_path):
    path = tmp_path / "f.h5"
    with h5py.File(path, "w") as f:
        f["s_a"] = np.ones((36, 4))
        f["s_b"] = np.full((36, 4), 1e39)
    store = FeatureStore(path)
    assert store["s_a"].shape == (36, 4)
    with pytest.raises(DataError, match="key s_b: values beyond float32's range"):
        store["s_b"]


def test_a_nan_in_a_json_result_names_the_field_and_writes_nothing(tmp_path):
    out = tmp_path / "r.json"
    with pytest.raises(DataError, match=r"r.json: results.val_seen\[1\].spl: holds nan"):
        write_json_atomic(out, {"results": {"val_seen": [{"spl": 1.0}, {"spl": math.nan}]}})
    assert list(tmp_path.iterdir()) == []


def test_init_from_another_architecture_names_the_weights_that_differ(tmp_path):
    from conftest import TINY
    from stratxplore.model import StratXplorePlanner
    from stratxplore.train.checkpoint import load_matching_weights

    small = StratXplorePlanner(TINY.model)
    other = StratXplorePlanner(replace(TINY.model, hidden=TINY.model.hidden * 2))
    with pytest.raises(DataError, match=r"init.pt: another architecture: \d+ weights have other shapes"):
        load_matching_weights(small, {"model": other.state_dict()}, "init.pt")
    with pytest.raises(DataError, match="none of its weights"):
        load_matching_weights(small, {"model": {"x": torch.zeros(1)}}, "init.pt")


# -- Options checked when parsed ----------------------------------------------------------------------------------

def _fails(argv, capsys) -> tuple[int, str]:
    """``main(argv)`` in this process: (exit code, its one line of error)."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as stop:
        code = stop.code
    return code, _one_line(capsys.readouterr().err)


@pytest.fixture
def afile(tmp_path):
    path = tmp_path / "a.json"
    path.write_text("[]")
    return path


TRAIN = ["train", "--config", "{root}/configs/tiny.yaml", "--out", "{tmp}/r"]
CASES = [  # (argv, words the line must hold); {tmp} is a fresh folder, {file} a file in it
    (["run", "--agent", "random", "--split", "val_seen", "--episodes", "-1", "--out", "{tmp}/p"], "--episodes"),
    (["run", "--agent", "random", "--split", "val_seen", "--episodes", "0", "--out", "{tmp}/p"], "--episodes"),
    (["run", "--agent", "random", "--split", "val_seen", "--max-steps", "-3", "--out", "{tmp}/p"], "--max-steps"),
    (["compare", "--max-steps", "-1"], "--max-steps"),
    (["study", "kidnap", "--max-steps", "-1"], "--max-steps"),
    (["study", "kidnap", "--radius", "nan"], "--radius"),
    (["study", "kidnap", "--radius", "inf"], "--radius"),
    (["study", "kidnap", "--seeds", "1", "1"], "--seeds"),
    (["run", "--agent", "random", "--split", "val_seen", "--out", "{tmp}/p", "--device", "toaster"], "--device"),
    (["run", "--agent", "random", "--split", "val_seen", "--out", "{tmp}/p", "--device", "cuda"], "--device"),
    (["run", "--agent", "random", "--split", "val_seen", "--out", "{tmp}/p", "--switch", "confidence_threshold=1.5"],
     "--switch: confidence_threshold"),
    (["run", "--agent", "random", "--split", "val_seen", "--out", "{tmp}/p", "--switch", "max_explorations=-2"],
     "--switch: max_explorations"),
    (["run", "--agent", "random", "--split", "val_seen", "--out", "{tmp}/p", "--switch", "relocated_threshold=x"],
     "--switch: relocated_threshold"),
    (["run", "--agent", "random", "--split", "val_seen", "--out", "{tmp}/p", "--planner", "opening_prior=1e39"],
     "--planner: opening_prior"),
    (["run", "--agent", "random", "--split", "val_seen", "--out", "{tmp}/p", "--planner", "mirror_ensemble=2"],
     "--planner: mirror_ensemble"),
    (["run", "--agent", "shortest", "--split", "test", "--out", "{tmp}/p"], "--split test"),
    (["run", "--agent", "random", "--split", "val_seen", "--out", "{tmp}"], "is a folder"),
    (["run", "--agent", "random", "--split", "val_seen", "--out", "{file}/p.json"], "is a file, not a folder"),
    (["run", "--agent", "neural", "--split", "val_seen", "--out", "{tmp}/p", "--checkpoint", "{tmp}/none.pt"],
     "--checkpoint"),
    (["study", "r2r", "--episodes", "-5"], "--episodes"),
    (["study", "calibrate", "--spl-tolerance", "-1"], "--spl-tolerance"),
    (["study", "calibrate", "--thresholds", "0.2", "2"], "--thresholds"),
    (["study", "calibrate", "--checkpoint", "{root}/results/checkpoints/default.weights.pt",
      "--stop-thresholds", "1.5"], "--stop-thresholds: must each be in"),
    (["study", "calibrate", "--stop-thresholds", "0.05"], "--stop-thresholds: need a planner"),
    (["study", "calibrate", "--first", "0"], "--first"),
    (["study", "switch", "--checkpoint", "{root}/results/checkpoints/default.weights.pt",
      "--stop-thresholds", "-0.1"], "--stop-thresholds: must each be in"),
    (["study", "ablations"], "--checkpoint"),
    (["study", "detector"], "--checkpoint"),
    (["study", "detector", "--checkpoint", "{root}/results/checkpoints/default.weights.pt", "--thresholds", "1.5"],
     "--thresholds: must each be in"),
    (["study", "detector", "--checkpoint", "{root}/results/checkpoints/default.weights.pt", "--caps", "0"],
     "--caps: must each be >= 1"),
    (["study", "detector", "--checkpoint", "{root}/results/checkpoints/default.weights.pt", "--stop-thresholds",
      "1.5"], "--stop-thresholds: must each be in"),
    (["study", "confidence", "--checkpoint", "{tmp}", "--split", "val_seen"], "is a folder"),
    ([*TRAIN, "--set", "optim.epochs=-1"], "optim.epochs must be >= 1"),
    ([*TRAIN, "--set", "optim.lr=abc"], "optim.lr must be a number"),
    ([*TRAIN, "--set", "batch_size=0"], "optim.batch_size must be >= 1"),
    ([*TRAIN, "--set", "runtime.device=toaster"], "runtime.device must be"),
    ([*TRAIN, "--set", "validation.splits=val_seen"], "validation.splits must be a list"),
    ([*TRAIN, "--set", "validation.select_on=val_unsen"], "validation.select_on must be one of the splits"),
    ([*TRAIN, "--set", "model.hidden=30", "model.heads=4"], "model.hidden (30) must be a multiple of model.heads"),
    (["train", "--out", "{file}"], "is a file, not a folder"),
    (["train", "--out", "{tmp}/r", "--config", "{tmp}/missing.yaml"], "--config"),
    (["features", "bev", "--scan", "x", "--viewpoint", "y", "--heading", "nan", "--png", "{tmp}/b.png"], "--heading"),
    (["evaluate", "--split", "val_seen", "{tmp}/missing.json"], "missing.json"),
    (["evaluate", "--split", "test", "{file}"], "no reference paths"),
    (["show", "--split", "val_seen", "--instr-id", "1", "--pred", "{tmp}/none.json"], "--pred"),
    (["report", "--results", "{tmp}/nowhere"], "--results"),
    (["average", "{file}", "{file}", "--out", "{tmp}/a.pt"], "a.json: not a PyTorch checkpoint"),
    (["data", "encode", "--split", "val_seen", "--max-length", "0"], "--max-length"),
]


@pytest.mark.parametrize("argv, named", CASES, ids=[" ".join(c[0][:2]) + f" {i}" for i, c in enumerate(CASES)])
def test_every_user_error_is_one_line_naming_what_is_wrong(tmp_path, afile, capsys, argv, named):
    argv = [a.format(tmp=tmp_path, file=afile, root=ROOT) for a in argv]
    started = time.perf_counter()
    code, line = _fails(argv, capsys)
    assert code in (1, 2) and named in line, line
    assert time.perf_counter() - started < 20  # found before the work, not after it
    assert [p.name for p in tmp_path.iterdir()] == [afile.name]  # nothing written


def test_a_malformed_recovery_or_kidnap_field_is_named_by_show_and_report(tmp_path, capsys, source, graphs):
    from stratxplore.env.tasks import load_task

    ep = load_task("r2r", "val_seen", source, graphs)[0]
    walk = [[v, 0.0, 0.0] for v in ep.path]
    for field, value, named in (("recovery", [{"target": "nowhere", "frontiers": []}], "recovery[0].target"),
                                ("recovery", {"a": 1}, "recovery: must be a list"),
                                ("kidnap", {"from": ep.path[0], "to": ep.path[1], "step": "2", "scenario": "close"},
                                 "kidnap.step")):
        pred = tmp_path / "p.json"
        pred.write_text(json.dumps([{"instr_id": ep.instr_id, "trajectory": walk, field: value}]))
        code, line = _fails(["show", "--split", "val_seen", "--instr-id", ep.instr_id, "--pred", pred,
                             "--png", tmp_path / "e.png"], capsys)
        assert code == 1 and f"{pred}: instr_id {ep.instr_id}: {named}" in line, line
        code, line = _fails(["report", "--split", "val_seen", "--neural", pred, "--stratxplore", pred,
                             "--results", tmp_path, "--out", tmp_path / "rep"], capsys)
        assert code == 1 and str(pred) in line and named in line, line


@pytest.mark.slow
def test_the_installed_command_prints_one_line_not_a_traceback(tmp_path):
    code, _, err = _cli("run", "--agent", "random", "--split", "val_seen", "--episodes", "-1", "--out", tmp_path / "p")
    assert code == 2 and "argument --episodes: must be a whole number >= 1, got '-1'" in _one_line(err)


def test_a_killed_writer_leaves_its_output_free(tmp_path):
    out = tmp_path / "o.json"
    holder = _holder(out)
    os.kill(holder.pid, signal.SIGKILL)
    holder.wait()
    with exclusive(out):
        write_json_atomic(out, [1])
    assert json.loads(out.read_text()) == [1] and not lock_path(out).exists()


def test_a_renamed_model_field_reads_by_its_old_name_in_files_and_checkpoints(tmp_path):
    from stratxplore.model.config import ModelConfig
    from stratxplore.train.config import load_config

    old = tmp_path / "old.yaml"
    old.write_text((ROOT / "configs" / "tiny.yaml").read_text())
    config = load_config(old)
    text = old.read_text().replace("model:\n", "model:\n  max_steps: 12\n", 1)
    old.write_text(text)
    assert load_config(old).model.step_embeddings == 12 and config.model.step_embeddings == 20
    assert ModelConfig.saved({"max_steps": 7}).step_embeddings == 7
    with pytest.raises(ValueError, match="model.max_steps is the old name of model.step_embeddings"):
        ModelConfig.read({"max_steps": 7, "step_embeddings": 8})
