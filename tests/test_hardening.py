"""Faults a researcher meets (untrusted checkpoints, interrupted work, reused run folders, bad records): each gets
a clear error or resumes to the right result."""

import json
import lzma
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from stratxplore.cli import main
from stratxplore.data.errors import DataError
from stratxplore.features.store import FeatureStore, done_path, partial_path
from stratxplore.model.weights import read_state
from stratxplore.train.checkpoint import load_checkpoint
from stratxplore.train.config import load_config, replaced, with_overrides
from stratxplore.train.trainer import Trainer, rank_state_path

ROOT = Path(__file__).resolve().parents[1]
BUNDLED = ROOT / "src" / "stratxplore" / "data" / "bundled"
TINY = load_config(ROOT / "configs" / "tiny.yaml")


class _Payload:
    """Unpickling this creates ``marker``: what a malicious checkpoint would do with a shell command."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return Path.touch, (self.marker,)


def test_a_checkpoint_with_a_pickle_payload_is_refused_and_never_runs(tmp_path, capsys):
    evil = tmp_path / "evil.pt"
    marker = tmp_path / "payload-ran"
    torch.save({"config": {"model": {}}, "model": {}, "payload": _Payload(marker)}, evil)
    with pytest.raises(DataError, match="evil.pt: refused: the file holds Python objects"):
        read_state(evil)
    with pytest.raises(DataError, match="refused"):
        load_checkpoint(evil)
    assert main(["run", "--agent", "neural", "--checkpoint", str(evil), "--split", "val_seen",
                 "--out", str(tmp_path / "p.json"), "--quiet"]) == 1
    assert "refused" in capsys.readouterr().err
    assert not marker.exists()
    # The payload is live: the unsafe load this project used to make runs it.
    torch.load(evil, weights_only=False)
    assert marker.exists()


BUILD = """
import os, signal, sys
import numpy as np
from stratxplore.features.store import write_view_features

out, stop_at, how = sys.argv[1], int(sys.argv[2]), sys.argv[3]
if how == "timer":  # a kill at an arbitrary moment, inside h5py's writes as likely as between them
    import threading
    threading.Timer(stop_at / 1000, lambda: os.kill(os.getpid(), signal.SIGKILL)).start()

def compute(key):
    i = int(key[-3:])
    if how != "timer" and i == stop_at:
        os.kill(os.getpid(), getattr(signal, how))
    if how == "timer":
        import time; time.sleep(0.002)
    return np.random.default_rng(i).standard_normal((36, 16)).astype(np.float32)

write_view_features(out, [f"scan_vp{i:03d}" for i in range(120)], compute, attrs={"dim": 16}, flush_every=25)
"""


def _as_from_a_terminal():
    # A shell that starts a job in the background (`cmd &`, nohup) makes it ignore SIGINT, and Python then installs
    # no KeyboardInterrupt handler; a terminal's Ctrl-C meets the default disposition, which these tests are about.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _build(out, stop_at=-1, how="SIGKILL"):
    return subprocess.run([sys.executable, "-c", BUILD, str(out), str(stop_at), how], capture_output=True, text=True,
                          preexec_fn=_as_from_a_terminal)


@pytest.mark.slow
@pytest.mark.parametrize("stop_at, how", [(0, "SIGKILL"), (24, "SIGKILL"), (25, "SIGKILL"), (26, "SIGKILL"),
                                          (119, "SIGKILL"), (60, "SIGINT"), (40, "timer"), (150, "timer")])
def test_an_interrupted_build_resumes_to_the_uninterrupted_store(tmp_path, stop_at, how):
    out = tmp_path / "views.h5"
    first = _build(out, stop_at, how)
    assert first.returncode != 0 or how == "timer", first.stderr
    if first.returncode != 0:
        assert not out.exists()
    again = _build(out)
    assert again.returncode == 0, again.stderr
    assert not partial_path(out).exists() and not done_path(out).exists()
    with h5py.File(out) as f:
        assert sorted(f) == [f"scan_vp{i:03d}" for i in range(120)] and f.attrs["dim"] == 16
        for i in range(120):
            expected = np.random.default_rng(i).standard_normal((36, 16)).astype(np.float32)
            assert np.array_equal(f[f"scan_vp{i:03d}"][()], expected), i
    assert FeatureStore(out).dim == 16


@pytest.mark.slow
def test_ctrl_c_during_features_build_prints_one_line_and_the_rerun_completes(tmp_path):
    out = tmp_path / "views_glove.h5"
    cmd = [sys.executable, "-m", "stratxplore.cli", "features", "build", "--embedding", "glove", "--out", str(out),
           "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_as_from_a_terminal)
    deadline = time.time() + 60
    while not partial_path(out).exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.02)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1 and "interrupted" in err
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    stats = json.loads(done.stdout)
    assert stats["written"] + stats["resumed"] == stats["viewpoints"] == 10567 and len(FeatureStore(out)) == 10567


def _external_root(tmp_path) -> Path:
    root = tmp_path / "data"
    for xz in BUNDLED.glob("connectivity/*.xz"):
        rel = xz.relative_to(BUNDLED).with_suffix("")
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_bytes(lzma.decompress(xz.read_bytes()))
    (root / "r2r").mkdir()
    (root / "r2r/R2R_val_seen.json").write_bytes(lzma.decompress((BUNDLED / "r2r/R2R_val_seen.json.xz").read_bytes()))
    return root


def test_a_reference_viewpoint_not_in_its_scan_is_named_by_check_and_run(tmp_path, capsys):
    root = _external_root(tmp_path)
    r2r = root / "r2r/R2R_val_seen.json"
    records = json.loads(r2r.read_text())
    records[5]["path"][2] = "0123456789abcdef0123456789abcdef"
    r2r.write_text(json.dumps(records))
    where = f"{r2r}: record 5 (path_id {records[5]['path_id']}): path[2]: viewpoint '0123456789abcdef0123456789abcdef'"
    assert main(["data", "check", "--data-root", str(root), "--quiet"]) == 1
    assert where in capsys.readouterr().out
    assert main(["run", "--data-root", str(root), "--agent", "shortest", "--split", "val_seen",
                 "--out", str(tmp_path / "p.json"), "--quiet"]) == 1
    assert where in capsys.readouterr().err and not (tmp_path / "p.json").exists()


def _trainer(out, source, **kwargs):
    config = replaced(TINY, train_episodes=4, val_episodes=2, checkpoint_every=1)
    return Trainer(config, out, source, progress=False, **kwargs)


@pytest.mark.slow
def test_a_folder_with_a_run_refuses_a_new_run_unless_resumed_or_forced(tmp_path, source):
    out = tmp_path / "run"
    _trainer(out, source).train()
    finished = (out / "last.pt").read_bytes()
    with pytest.raises(DataError, match="already holds a run .*--resume.*--force"):
        _trainer(out, source)
    assert (out / "last.pt").read_bytes() == finished  # nothing replaced
    with pytest.raises(DataError, match="pass one of them"):
        _trainer(out, source, resume=True, force=True)
    forced = _trainer(out, source, force=True)
    assert forced.state["step"] == 0 and not (out / "last.pt").exists() and not (out / "best.pt").exists()


@pytest.mark.slow
def test_run_files_are_atomic_keep_the_umask_and_stale_temp_files_go(tmp_path, source):
    out = tmp_path / "run"
    out.mkdir()
    stale = out / ".last.pt.abc123.tmp"
    stale.write_bytes(b"half a checkpoint")
    old = os.umask(0o022)
    try:
        _trainer(out, source).train(max_batches=1)
    finally:
        os.umask(old)
    assert not stale.exists()
    for name in ("last.pt", "config.yaml", "last.yaml"):
        assert (out / name).stat().st_mode & 0o777 == 0o644, name
    assert not list(out.glob(".*.tmp"))


@pytest.mark.slow
def test_missing_or_damaged_random_states_are_clear_errors(tmp_path, source):
    out = tmp_path / "run"
    trainer = _trainer(out, source)
    trainer.train(max_batches=1)
    state = torch.load(out / "last.pt", weights_only=True)
    del state["rng"]
    torch.save(state, out / "last.pt")
    with pytest.raises(DataError, match="last.pt: no random states"):
        _trainer(out, source, resume=True)
    # Another process's random states live beside the checkpoint: missing or truncated, resume refuses clearly.
    trainer.rank = 1
    trainer.save("last.pt")
    rng = rank_state_path(out / "last.pt", 1, trainer.state["step"])
    rng.write_bytes(rng.read_bytes()[:40])
    with pytest.raises(DataError, match="rank1.step1.rng: unreadable random states"):
        trainer._resume(out / "last.pt")
    rng.unlink()
    with pytest.raises(DataError, match="missing: rank 1's random states for step 1"):
        trainer._resume(out / "last.pt")


def test_unknown_set_keys_and_embeddings_name_what_is_valid(tmp_path, capsys):
    with pytest.raises(DataError, match="unknown config field 'nope.x'; the fields are: .*optim"):
        with_overrides(TINY, ["nope.x=1"])
    with pytest.raises(DataError, match="unknown config field 'model.nope'; the fields of 'model' are: .*hidden"):
        with_overrides(TINY, ["model.nope=1"])
    with pytest.raises(DataError, match="embedding must be one of 'minilm', 'glove', got 'foo'"):
        with_overrides(TINY, ["embedding=foo"])
    assert with_overrides(TINY, ["model.hidden=48"]).model.hidden == 48
    tiny = str(ROOT / "configs" / "tiny.yaml")
    for item, message in (("nope.x=1", "unknown config field 'nope.x'"), ("embedding=foo", "embedding must be one of")):
        assert main(["train", "--config", tiny, "--out", str(tmp_path / "r"), "--set", item, "--quiet"]) == 1
        err = capsys.readouterr().err
        assert message in err and "KeyError" not in err and "error: 'nope'" not in err


def test_an_unknown_viewpoint_is_a_sentence_not_a_key_repr(graphs):
    with pytest.raises(KeyError) as err:
        graphs["17DRP5sb8fy"].node("nope")
    assert str(err.value) == "scan 17DRP5sb8fy: viewpoint 'nope': not an included viewpoint"


def test_spl_reference_matches_duet_on_request(source, graphs):
    from stratxplore.env.tasks import load_task
    from stratxplore.eval.evaluate import evaluate, load_predictions

    episodes = load_task("r2r", "val_unseen", source, graphs)
    predictions = load_predictions(ROOT / "results" / "epoch1_b8" / "neural_val_unseen.json")
    standard = evaluate(predictions, episodes, graphs).summary
    duet = evaluate(predictions, episodes, graphs, spl_reference="path").summary
    assert round(standard["spl"], 4) == 19.0817 and round(duet["spl"], 4) == 19.1087
    assert {k: round(v, 4) for k, v in standard.items() if k != "spl"} == \
        {k: round(v, 4) for k, v in duet.items() if k != "spl"}
    with pytest.raises(ValueError, match="unknown SPL reference"):
        evaluate(predictions, episodes, graphs, spl_reference="nope")


ONE_LOAD = """
import sys
from stratxplore.agents.factory import AgentFactory, AgentOptions
from stratxplore.data.source import DataSource
from stratxplore.env.graph import GraphStore
from stratxplore.env.tasks import load_task
from stratxplore.eval.runner import run_agent
from stratxplore.features.embeddings import minilm

source = DataSource.resolve()
graphs = GraphStore(source)
factory = AgentFactory(source, graphs, AgentOptions(checkpoint=sys.argv[1]))
episodes = load_task("r2r", "val_seen", source, graphs)[:4]
for name in ("neural", "stratxplore"):
    run_agent(factory.make(name), episodes, graphs, max_steps=3, progress=False)
print(minilm.cache_info().misses, "training code loaded:", "stratxplore.train" in sys.modules)
"""


@pytest.mark.slow
def test_the_text_encoder_loads_once_silently_and_agents_need_no_training_code():
    weights = ROOT / "results" / "checkpoints" / "default.weights.pt"
    done = subprocess.run([sys.executable, "-c", ONE_LOAD, str(weights)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["1", "training", "code", "loaded:", "False"]
    assert "Loading weights" not in done.stderr


def test_a_cuda_device_without_cuda_is_a_clear_error(tmp_path, source):
    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA: the error case cannot happen here")
    with pytest.raises(DataError, match="CUDA is not available"):
        Trainer(replaced(TINY, device="cuda"), tmp_path / "run", source, progress=False)


def _scans_of_tiny_run(config, source, graphs):
    import random

    from stratxplore.env.tasks import fixed_sample, load_task

    train = list(load_task("r2r", config.train_split, source, graphs))
    random.Random(config.seed * 1000).shuffle(train)
    scans = {ep.scan for ep in train[:config.train_episodes]}
    for split in config.validation.splits:
        episodes = load_task("r2r", split, source, graphs)
        scans |= {ep.scan for ep in fixed_sample(episodes, config.validation.episodes) + episodes[:2]}
    return scans


@pytest.mark.slow
def test_a_users_768_d_features_train_and_run(tmp_path, source, graphs, capsys):
    config = with_overrides(TINY, ["train_episodes=4", "validation.episodes=2"])
    store = tmp_path / "clip.h5"
    rng = np.random.default_rng(0)
    with h5py.File(store, "w") as f:
        for scan in sorted(_scans_of_tiny_run(config, source, graphs)):
            for vp in graphs[scan].ids:
                f.create_dataset(f"{scan}_{vp}", data=rng.standard_normal((36, 768)).astype(np.float32))
    out = tmp_path / "run"
    tiny = str(ROOT / "configs" / "tiny.yaml")
    assert main(["train", "--config", tiny, "--out", str(out), "--quiet", "--set", "train_episodes=4",
                 "validation.episodes=2", "model.feature_dim=768", f"features={store}"]) == 0
    capsys.readouterr()
    pred = tmp_path / "pred.json"
    assert main(["run", "--agent", "neural", "--checkpoint", str(out / "best.weights.pt"), "--split", "val_seen",
                 "--episodes", "2", "--features", str(store), "--out", str(pred), "--quiet"]) == 0
    assert len(json.loads(pred.read_text())) == 2
    # The planner reads the store's 768-d views: a 385-d store is refused by name.
    small = tmp_path / "small.h5"
    with h5py.File(small, "w") as f:
        f.create_dataset("s_a", data=np.zeros((36, 385), np.float32))
    assert main(["run", "--agent", "neural", "--checkpoint", str(out / "best.weights.pt"), "--split", "val_seen",
                 "--episodes", "2", "--features", str(small), "--out", str(pred), "--quiet"]) == 1
    assert "small.h5: 385-d view features, but the planner reads 768-d" in capsys.readouterr().err
