"""Pre-training losses fall on a small real subset; two processes give the gradients of one."""

import os
from dataclasses import replace
from pathlib import Path

import pytest
import torch
import torch.multiprocessing as mp

from stratxplore.train.config import load_config, replaced

pytestmark = pytest.mark.slow

TINY = load_config(Path(__file__).resolve().parents[1] / "configs" / "tiny.yaml")


@pytest.mark.parametrize("task", ["sap", "mlm", "mrc", "dp", "og"])
def test_pretraining_losses_fall(task, tmp_path, source):
    from stratxplore.train.pretrain import Pretrainer

    model = replace(TINY.model, mrc_classes=1091, og_dim=50, hidden=64)
    config = replaced(TINY, model=model, pretrain_tasks={task: 1.0}, pretrain_steps=40, train_episodes=8,
                     batch_size=8, lr=3e-3, checkpoint_every=1000)
    trainer = Pretrainer(config, tmp_path / task, source, progress=False)
    result = trainer.train()
    first, last = result["mean_loss_first_last"][task]
    assert last < 0.9 * first, (first, last)
    if task == "dp":
        kinds = result["perturbations"]
        assert sum(kinds.values()) == 40 * 8 and kinds["backtrack"] and kinds["frontier"] and kinds["nearby"]


def _grads(rank: int, world: int, episodes, out: str, port: int):
    from stratxplore.agents.neural import NeuralPolicy
    from stratxplore.data.source import DataSource
    from stratxplore.env.graph import GraphStore
    from stratxplore.features.embeddings import CachedEmbedder, GloVeEmbedder
    from stratxplore.features.provider import ObjectObservations
    from stratxplore.model import StratXplorePlanner
    from stratxplore.train.imitation import imitation_loss
    from stratxplore.train.trainer import average_gradients

    if world > 1:
        os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
        torch.distributed.init_process_group("gloo", rank=rank, world_size=world)
    torch.set_num_threads(1)
    source = DataSource.resolve()
    graphs = GraphStore(source)
    obs = ObjectObservations(source, CachedEmbedder(GloVeEmbedder(), os.path.join(out, "cache")))
    torch.manual_seed(0)
    model = StratXplorePlanner(TINY.model)
    policy = NeuralPolicy(model, obs.views, graphs)
    shard = episodes[rank::world]
    loss, stats = imitation_loss(policy, shard, graphs, replaced(TINY, max_steps=6, recipe="duet"), 7, world)
    assert stats["sampled_steps"] > 0
    loss.backward()
    average_gradients(model, world)
    if rank == 0:
        torch.save({k: p.grad for k, p in model.named_parameters() if p.grad is not None},
                   os.path.join(out, f"grads{world}.pt"))
    if world > 1:
        torch.distributed.destroy_process_group()


def test_two_processes_give_the_gradients_of_one(tmp_path, source, graphs):
    from stratxplore.env.tasks import load_task

    episodes = load_task("r2r", "val_seen", source, graphs)[:4]
    _grads(0, 1, episodes, str(tmp_path), 0)
    port = 29500 + os.getpid() % 1000
    mp.spawn(_grads, args=(2, episodes, str(tmp_path), port), nprocs=2, join=True)
    one, two = torch.load(tmp_path / "grads1.pt"), torch.load(tmp_path / "grads2.pt")
    assert one.keys() == two.keys() and len(one) > 10
    for k in one:
        assert torch.allclose(one[k], two[k], atol=1e-6, rtol=1e-4), k
