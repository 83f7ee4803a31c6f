from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

from stratxplore.data.connectivity import Connectivity
from stratxplore.data.source import DataSource
from stratxplore.env.graph import GraphStore, NavGraph
from stratxplore.train.config import load_config

# Property tests draw the same examples in every run (a suite that passes once passes again); the cases they once
# found are kept as @example.
settings.register_profile("deterministic", derandomize=True, database=None)
settings.load_profile("deterministic")

TINY = load_config(Path(__file__).resolve().parents[1] / "configs" / "tiny.yaml")


@pytest.fixture(scope="session", autouse=True)
def _private_cache(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("STRATXPLORE_CACHE", str(tmp_path_factory.mktemp("cache")))
    mp.delenv("STRATXPLORE_DATA_ROOT", raising=False)
    yield
    mp.undo()


@pytest.fixture(scope="session")
def source():
    return DataSource.resolve()


@pytest.fixture(scope="session")
def graphs(source):
    return GraphStore(source)


def make_graph(points, edges, scan="toy") -> NavGraph:
    """A NavGraph from explicit positions and undirected edges (node i is named 'v{i}')."""
    n = len(points)
    nav = np.zeros((n, n), dtype=bool)
    for a, b in edges:
        nav[a, b] = nav[b, a] = True
    conn = Connectivity(scan, tuple(f"v{i}" for i in range(n)), np.asarray(points, dtype=float),
                        np.full(n, 1.5), nav)
    return NavGraph.from_connectivity(conn)


class NoObjects:
    """Observations without objects, for the recovery module's memories (dimension 4) on hand-made graphs."""

    dim = 4

    def entities(self, instruction):
        return [], np.zeros((0, 4))

    def knowledge(self, scan, viewpoint):
        return np.zeros((36, 4))


@pytest.fixture
def line_graph():
    """v0 - v1 - v2 - v3 one metre apart on the x axis, and v4 seven metres past v3."""
    return make_graph([(0, 0, 0), (1, 0, 0), (2, 0, 0), (3, 0, 0), (10, 0, 0)], [(0, 1), (1, 2), (2, 3), (3, 4)])


@pytest.fixture(scope="session")
def minilm(tmp_path_factory):
    from stratxplore.features.embeddings import CachedEmbedder, MiniLMEmbedder

    return CachedEmbedder(MiniLMEmbedder(), tmp_path_factory.mktemp("embeddings"))


@pytest.fixture(scope="session")
def glove_obs(source, tmp_path_factory):
    from stratxplore.features.embeddings import CachedEmbedder, GloVeEmbedder
    from stratxplore.features.provider import ObjectObservations

    return ObjectObservations(source, CachedEmbedder(GloVeEmbedder(), tmp_path_factory.mktemp("glove")))


@pytest.fixture(scope="session")
def val_seen(source, graphs):
    from stratxplore.env.tasks import load_task

    return load_task("r2r", "val_seen", source, graphs)


def tiny_policy(views, graphs, **model):
    """A NeuralPolicy on the tiny config (fields of ``model`` replaced), seeded."""
    import torch

    from stratxplore.agents.neural import NeuralPolicy
    from stratxplore.model import StratXplorePlanner

    torch.manual_seed(0)
    return NeuralPolicy(StratXplorePlanner(replace(TINY.model, **model)), views, graphs)
