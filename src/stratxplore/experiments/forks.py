"""Forked episodes: what exploring now does, at the agent's own states (the learned switch's data; DESIGN 7).

Each episode is run by the planner wrapped in a recovery module that never fires but keeps its memories and the
learned switch's features at every step (``RecoveryModule(record=True)``). In a share of the episodes (``perturb``)
one move, at a step drawn by a generator seeded with (instr_id, seed), goes to a random other candidate: the planner
is better on train's houses than on new ones, and a wrong turn puts it where it is on unseen houses, off course.
At every later step where the planner moves, the episode is saved; from each saved state a fork explores now (to
the frontier the scores rank ``rank``: 0 the best, up to ``ranks - 1``) and the planner goes on from there with the
switch off. "Going on" needs no fork: the planner is deterministic, so it is the episode itself. Each fork is
labelled by its success and final distance to the goal, next to the episode's own.
"""

import hashlib
import json
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..agents.policy import Policy
from ..agents.recovery_agent import RecoveryAgent
from ..data.io import atomic_write, write_json_atomic
from ..data.r2r import Episode
from ..env.batch import BatchEnv, Observation
from ..env.graph import NavGraph
from ..eval.evaluate import evaluate
from ..eval.runner import SavedEpisode, resume_agent, run_agent, snapshot
from ..features.provider import ObjectObservations
from ..recovery import RecoveryConfig
from ..recovery.switch_features import FEATURES
from ..recovery.targets import is_lost, off_course, remaining_reference

NEVER = RecoveryConfig(confidence_threshold=0.0, switch_candidates="all")  # c_thresh 0 over all: never fires
FRONTIER_FIELDS = ("score", "probability", "action", "recency", "novelty", "alignment", "distance", "confidence",
                   "planner")


@dataclass(frozen=True)
class ForkConfig:
    perturb: float = 0.5  # share of episodes with one random move before their forks
    ranks: int = 1  # fork to each of the best ``ranks`` frontiers
    seed: int = 0
    max_steps: int = 15
    chunk: int = 128  # episodes forked together (their saved states are held in memory)


@dataclass
class Forks:
    """One row per fork, as arrays; ``features`` (n, len(FEATURES)) as the switch read them at the fork."""

    instr_id: np.ndarray
    step: np.ndarray
    rank: np.ndarray
    explored: np.ndarray  # a frontier of that rank existed (else the fork is the episode itself)
    features: np.ndarray
    frontier: np.ndarray  # (n, len(FRONTIER_FIELDS)) the explored frontier's scores (0 where none)
    explore_success: np.ndarray
    explore_distance: np.ndarray
    continue_success: np.ndarray
    continue_distance: np.ndarray
    off_course: np.ndarray  # the agent stood off course at the fork (DESIGN 9)

    @property
    def gain(self) -> np.ndarray:
        """Exploring's change in success against going on: -1, 0 or +1."""
        return self.explore_success - self.continue_success

    def __len__(self) -> int:
        return len(self.step)

    def select(self, mask: np.ndarray) -> "Forks":
        return Forks(**{f.name: getattr(self, f.name)[mask] for f in fields(self)})

    def save(self, path) -> None:
        atomic_write(path, lambda fh: np.savez_compressed(fh, **{f.name: getattr(self, f.name) for f in fields(self)}),
                     binary=True)

    @classmethod
    def load(cls, path) -> "Forks":
        with np.load(path, allow_pickle=False) as data:
            return cls(**{f.name: data[f.name] for f in fields(cls)})


def forks_made_with(checkpoint, dataset: str, train_episodes: int, config: ForkConfig) -> dict:
    """What a set of forks depends on: the planner's weights (their digest), the task, the sample and ``config``."""
    digest = hashlib.sha256()
    with open(checkpoint, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return {"weights_sha256": digest.hexdigest(), "dataset": dataset, "train_episodes": train_episodes,
            **asdict(config)}


def save_forks(folder: Path, forks: Forks, made_with: dict) -> None:
    """``forks.npz`` in ``folder``, then ``forks.json`` saying what they were made with (each written whole)."""
    folder.mkdir(parents=True, exist_ok=True)
    forks.save(folder / "forks.npz")
    write_json_atomic(folder / "forks.json", made_with, indent=2)


def collected_before(folder: Path, made_with: dict) -> bool:
    """``folder`` holds forks made with ``made_with`` (an interrupted study's, to be read instead of collected)."""
    try:
        return (folder / "forks.npz").is_file() and json.loads((folder / "forks.json").read_text()) == made_with
    except (OSError, ValueError):
        return False


def perturbation(episode: Episode, config: ForkConfig) -> int | None:
    """The step of the episode's random move, or None (a share ``1 - perturb`` of episodes keep the planner's)."""
    rng = np.random.default_rng([config.seed, zlib.crc32(episode.instr_id.encode())])
    if rng.random() >= config.perturb:
        return None
    return int(rng.integers(max(len(episode.path) - 1, 1)))


class _Perturbed:
    """The agent, with one move of each perturbed episode sent to a random other candidate."""

    def __init__(self, agent: RecoveryAgent, steps: Mapping[str, int | None], seed: int):
        self.agent, self.steps, self.seed, self.name = agent, steps, seed, agent.name

    def reset(self, observations: Sequence[Observation]) -> None:
        self.agent.reset(observations)

    def act(self, observations: Sequence[Observation]) -> list:
        actions = self.agent.act(observations)
        for k, (o, a) in enumerate(zip(observations, actions)):
            if o.done or a is None or self.steps.get(o.instr_id) != o.step:
                continue
            chosen = a if isinstance(a, str) else a[-1]
            others = [c.viewpoint_id for c in o.candidates if c.viewpoint_id != chosen]
            if others:
                rng = np.random.default_rng([self.seed, zlib.crc32(o.instr_id.encode()), 1])
                actions[k] = others[int(rng.integers(len(others)))]
        return actions


class _Forcer:
    """The ``intervene`` hook of the forks: each resumed episode explores at its first decision."""

    def __init__(self, agent: RecoveryAgent, rank: int):
        self.agent, self.rank, self.forced = agent, rank, set()

    def __call__(self, env: BatchEnv, obs: list[Observation]) -> list[Observation]:
        for o in obs:
            if o.instr_id not in self.forced:
                self.agent.module(o.instr_id).force_exploration(self.rank)
                self.forced.add(o.instr_id)
        return obs


def _outcomes(trajectories, episodes, graphs) -> dict[str, tuple[float, float]]:
    report = evaluate(trajectories, episodes, graphs)
    return {iid: (float(sr), float(ne)) for iid, sr, ne in zip(report.instr_ids, report.metrics["sr"],
                                                                report.metrics["ne"])}


def _walk(policy, observations, episodes, graphs, config, keep: bool):
    """The episodes as the planner walks them (one move of each perturbed one random), with the switch's features,
    whether the agent stood off course and whether it was lost (``targets.is_lost``) at every step where it moved;
    ``keep``: each such state saved too."""
    steps = {ep.instr_id: perturbation(ep, config) for ep in episodes}
    base = RecoveryAgent(policy, observations, NEVER, record=True)
    saved: dict[str, dict[int, SavedEpisode]] = {ep.instr_id: {} for ep in episodes}
    where: dict[tuple[str, int], bool] = {}  # (instr_id, step) -> off course there
    lost: dict[tuple[str, int], bool] = {}  # (instr_id, step) -> no unvisited candidate on course there

    def look(env: BatchEnv, obs: list[Observation]) -> list[Observation]:
        trajectories = None
        for i, o in enumerate(obs):
            p = steps[o.instr_id]
            if not o.done and o.step < config.max_steps and (p is None or o.step > p):
                if keep:
                    saved[o.instr_id][o.step] = snapshot(env, base, i, o)
                trajectories = trajectories or env.trajectories()
                graph = graphs[o.scan]
                walked = {graph.node(v) for v, _, _ in trajectories[i]["trajectory"]}
                remaining = remaining_reference([graph.node(v) for v in o.episode.path], walked)
                where[o.instr_id, o.step] = off_course(float(graph.distances[o.node, remaining].min()))
                candidates = [c.ix for c in o.candidates]
                to_remaining = graph.distances[np.ix_(candidates, remaining)].min(1, initial=np.inf)
                lost[o.instr_id, o.step] = is_lost(to_remaining, np.array([c in walked for c in candidates], bool))
        return obs

    own = _outcomes(run_agent(_Perturbed(base, steps, config.seed), episodes, graphs, max_steps=config.max_steps,
                              progress=False, intervene=look), episodes, graphs)
    # Where the module decided (the planner moved there); where it stopped, there is nothing to fork.
    decided = {(iid, t): base.module(iid).features[t] for iid, t in where if t in base.module(iid).features}
    return own, saved, where, lost, decided


def step_records(policy: Policy, observations: ObjectObservations, episodes: Sequence[Episode],
                 graphs: Mapping[str, NavGraph], config: ForkConfig = ForkConfig(perturb=0.0),
                 progress: bool = True) -> dict[str, np.ndarray]:
    """At every step where the planner moves (greedily, unless ``config.perturb``): the episode, the step, the
    switch's features, whether the agent is off course and whether it is lost (``targets.is_lost``); the detectors
    are judged on these, and the progress detector fit on them."""
    rows = []
    for first in tqdm(range(0, len(episodes), config.chunk), desc="steps", unit="chunk", disable=not progress):
        _, _, where, lost, decided = _walk(policy, observations, episodes[first:first + config.chunk], graphs,
                                           config, keep=False)
        rows += [(iid, t, x, where[iid, t], lost[iid, t]) for (iid, t), x in decided.items()]
    return {"instr_id": np.array([r[0] for r in rows], dtype=str), "step": np.array([r[1] for r in rows], dtype=int),
            "features": np.array([r[2] for r in rows], dtype=float).reshape(len(rows), len(FEATURES)),
            "off_course": np.array([r[3] for r in rows], dtype=bool),
            "lost": np.array([r[4] for r in rows], dtype=bool)}


def _fork_chunk(policy, observations, episodes, graphs, config) -> list[dict]:
    own, saved, where, _, features = _walk(policy, observations, episodes, graphs, config, keep=True)
    todo = {iid: sorted(t for t in states if (iid, t) in features) for iid, states in saved.items()}
    rows = []
    for rank in range(config.ranks):
        for r in range(max(map(len, todo.values()), default=0)):
            batch = [saved[iid][ts[r]] for iid, ts in todo.items() if len(ts) > r]
            fork = RecoveryAgent(policy, observations, NEVER)
            outcome = _outcomes(resume_agent(fork, batch, graphs, max_steps=config.max_steps, progress=False,
                                             intervene=_Forcer(fork, rank)), episodes, graphs)
            for s in batch:
                iid, t = s.instr_id, todo[s.instr_id][r]
                log = fork.logs[iid]
                chosen = log.decisions[0].selection if log.explorations else None
                frontier = next(f for f in chosen.ranked if f.node == chosen.target) if chosen else None
                rows.append({"instr_id": iid, "step": t, "rank": rank, "explored": bool(log.explorations),
                             "features": features[iid, t],
                             "frontier": [float(getattr(frontier, k)) if frontier else 0.0 for k in FRONTIER_FIELDS],
                             "explore": outcome[iid], "continue": own[iid], "off_course": where[iid, t]})
    return rows


def collect_forks(policy: Policy, observations: ObjectObservations, episodes: Sequence[Episode],
                  graphs: Mapping[str, NavGraph], config: ForkConfig = ForkConfig(), progress: bool = True) -> Forks:
    """Every fork of ``episodes`` (see the module's docstring), ``config.chunk`` episodes at a time."""
    rows = []
    for first in tqdm(range(0, len(episodes), config.chunk), desc="forks", unit="chunk", disable=not progress):
        rows += _fork_chunk(policy, observations, episodes[first:first + config.chunk], graphs, config)
    n = len(rows)
    return Forks(instr_id=np.array([r["instr_id"] for r in rows], dtype=str),
                 step=np.array([r["step"] for r in rows], dtype=int),
                 rank=np.array([r["rank"] for r in rows], dtype=int),
                 explored=np.array([r["explored"] for r in rows], dtype=bool),
                 features=np.array([r["features"] for r in rows], dtype=float).reshape(n, len(FEATURES)),
                 frontier=np.array([r["frontier"] for r in rows], dtype=float).reshape(n, len(FRONTIER_FIELDS)),
                 explore_success=np.array([r["explore"][0] for r in rows]),
                 explore_distance=np.array([r["explore"][1] for r in rows]),
                 continue_success=np.array([r["continue"][0] for r in rows]),
                 continue_distance=np.array([r["continue"][1] for r in rows]),
                 off_course=np.array([r["off_course"] for r in rows], dtype=bool))
