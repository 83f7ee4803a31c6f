"""The kidnapping study (the paper's Table III): relocate each agent once, mid-episode, and measure what it costs.

Protocol (the paper gives scenarios and numbers, not the protocol; this one is written down in docs/studies.md):
one kidnap per episode after decision step ``k = max(2, ceil((|R| - 1) / 2))``; an episode that stopped before step k
is left as it is (and counted); the agent is relocated without an action step, its heading and every memory kept,
and goes on from where it lands. Destinations, drawn uniformly by a generator seeded with (instr_id, seed):

- ``visited``: a node of the trajectory so far, other than the current one;
- ``guiding``: a node of the reference path, other than the current one, more than 3 m from the goal;
- ``3-hop``: a node 1 to 3 hops (full graph) from the trajectory so far, on neither the trajectory nor the reference;
- ``close``: a node within ``radius`` (3 m, geodesic) of the reference path, not on it and not adjacent to it.

``run_kidnapped`` is one kidnapped run as defined; the study runs ``kidnap_runs``, which gives the same trajectories
for all scenarios and seeds at once, taking the steps before step k once and each distinct continuation once.
"""

import copy
import math
import time
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..agents.base import Agent
from ..data.io import atomic_write, write_json_atomic
from ..data.r2r import Episode
from ..env.batch import BatchEnv, Observation
from ..env.graph import NavGraph
from ..eval.evaluate import evaluate
from ..eval.runner import SavedEpisode, resume_agent, run_agent, snapshot
from .paper import TABLE_III

SCENARIOS = ("visited", "guiding", "3-hop", "close")


def kidnap_step(episode: Episode) -> int:
    """The decision step after which the agent is relocated."""
    return max(2, math.ceil((len(episode.path) - 1) / 2))


def destinations(scenario: str, graph: NavGraph, walked: Sequence[int], reference: Sequence[int],
                 radius: float = 3.0) -> list[int]:
    """Every node the scenario allows, in node order; ``walked`` is the trajectory so far (its last node is where
    the agent stands, which is never a destination: a kidnap there would move nobody)."""
    current, on_walk, on_ref = walked[-1], set(walked), set(reference)
    if scenario == "visited":
        return sorted(on_walk - {current})
    if scenario == "guiding":
        goal = reference[-1]
        return sorted(n for n in on_ref if n != current and graph.distances[n, goal] > 3.0)
    if scenario == "3-hop":
        frontier, near = set(on_walk), set()
        for _ in range(3):
            frontier = {int(j) for n in frontier for j in graph.neighbours[n]} - on_walk - near
            near |= frontier
        return sorted(near - on_ref)
    if scenario == "close":
        to_ref = graph.distances[:, list(reference)].min(axis=1)
        beside = {int(j) for n in reference for j in graph.neighbours[n]}
        return [n for n in range(len(graph))
                if to_ref[n] <= radius and n != current and n not in on_ref and n not in beside]
    raise ValueError(f"unknown kidnapping scenario {scenario!r} (known: {', '.join(SCENARIOS)})")


def draw(candidates: Sequence[int], instr_id: str, seed: int) -> int | None:
    """One destination, uniformly, from a generator seeded by (instr_id, seed); None when there is none."""
    if not candidates:
        return None
    rng = np.random.default_rng([seed, zlib.crc32(instr_id.encode())])
    return candidates[int(rng.integers(len(candidates)))]


def _due(obs: Sequence[Observation], handled) -> list[int]:
    """The rows still running that have reached their kidnap step and are not in ``handled`` (by instr_id)."""
    return [i for i, o in enumerate(obs) if not o.done and o.instr_id not in handled
            and o.step >= kidnap_step(o.episode)]


@dataclass
class Kidnapper:
    """The ``intervene`` hook of ``run_agent``: relocates each episode once, when it has taken ``k`` actions."""

    graphs: Mapping[str, NavGraph]
    scenario: str
    seed: int
    radius: float = 3.0

    def __post_init__(self):
        self.records: dict[str, dict] = {}  # instr_id -> the kidnap, or {"skipped": why}

    def __call__(self, env: BatchEnv, obs: list[Observation]) -> list[Observation]:
        due = _due(obs, self.records)
        if not due:
            return obs
        trajectories = env.trajectories()
        for i in due:
            o, graph = obs[i], self.graphs[obs[i].scan]
            walked = [graph.node(v) for v, _, _ in trajectories[i]["trajectory"]]
            reference = [graph.node(v) for v in o.episode.path]
            to = draw(destinations(self.scenario, graph, walked, reference, self.radius), o.instr_id, self.seed)
            if to is None:
                self.records[o.instr_id] = {"skipped": "no destination"}
                continue
            env.relocate(i, graph.ids[to])
            self.records[o.instr_id] = {"step": o.step, "from": o.viewpoint, "to": graph.ids[to],
                                        "scenario": self.scenario, "seed": self.seed}
        return env.observations()


def run_kidnapped(agent: Agent, episodes: Sequence[Episode], graphs: Mapping[str, NavGraph], scenario: str,
                  seed: int, max_steps: int = 15, radius: float = 3.0, progress: bool = True) -> list[dict]:
    """Leaderboard trajectories, each with ``"kidnap": {"step", "from", "to", "scenario", "seed"}`` when it was
    kidnapped (episodes that stopped before step k, or had no destination, have none)."""
    kidnapper = Kidnapper(graphs, scenario, seed, radius)
    trajectories = run_agent(agent, episodes, graphs, max_steps=max_steps, progress=progress, intervene=kidnapper)
    for t in trajectories:
        record = kidnapper.records.get(t["instr_id"])
        if record and "skipped" not in record:
            t["kidnap"] = record
    return trajectories


def kidnap_runs(agent: Agent, episodes: Sequence[Episode], graphs: Mapping[str, NavGraph],
                runs: Sequence[tuple[str, int]], max_steps: int = 15, radius: float = 3.0,
                progress: bool = True) -> tuple[list[dict], dict[tuple[str, int], list[dict]]]:
    """The agent's trajectories without a kidnap, and for each (scenario, seed) of ``runs`` what ``run_kidnapped``
    gives, for a fraction of its cost: the steps before a kidnap are the same in every run, so the run without a
    kidnap saves each episode at its step k and the kidnapped runs go on from there; and the runs that send an
    episode to the same node share that continuation (a deterministic agent, the same input: the same output)."""
    saved: dict[str, SavedEpisode] = {}
    walked: dict[str, tuple[int, list[str]]] = {}  # instr_id -> (step k, the viewpoints walked until then)

    def fork(env: BatchEnv, obs: list[Observation]) -> list[Observation]:
        due = _due(obs, saved)
        trajectories = env.trajectories() if due else []
        for i in due:
            saved[obs[i].instr_id] = snapshot(env, agent, i, obs[i])
            walked[obs[i].instr_id] = (obs[i].step, [v for v, _, _ in trajectories[i]["trajectory"]])
        return obs

    baseline = run_agent(agent, episodes, graphs, max_steps=max_steps, progress=progress, intervene=fork)
    by_id = {ep.instr_id: ep for ep in episodes}
    targets: dict[tuple[str, int], dict[str, str]] = {run: {} for run in runs}  # run -> instr_id -> viewpoint
    for iid, (_, path) in walked.items():
        graph = graphs[by_id[iid].scan]
        route, reference = [graph.node(v) for v in path], [graph.node(v) for v in by_id[iid].path]
        for scenario, seed in runs:
            to = draw(destinations(scenario, graph, route, reference, radius), iid, seed)
            if to is not None:
                targets[scenario, seed][iid] = graph.ids[to]
    # Each distinct (episode, destination) once; a round holds each episode at most once (the agent keeps one
    # memory per instr_id).
    wanted = {iid: sorted({t[iid] for t in targets.values() if iid in t}) for iid in walked}
    continued: dict[tuple[str, str], dict] = {}
    for r in range(max(map(len, wanted.values()), default=0)):
        jumps = {iid: to[r] for iid, to in wanted.items() if len(to) > r}
        trajectories = resume_agent(agent, [saved[iid] for iid in jumps], graphs, max_steps=max_steps,
                                    progress=progress, intervene=_Jump(jumps))
        continued.update(((t["instr_id"], jumps[t["instr_id"]]), t) for t in trajectories)
    out = {}
    for scenario, seed in runs:
        out[scenario, seed] = run = []
        for t in baseline:
            to = targets[scenario, seed].get(t["instr_id"])
            if to is None:  # stopped before step k, or nowhere to go: the episode as it was
                run.append(copy.deepcopy(t))
                continue
            step, path = walked[t["instr_id"]]
            run.append({**copy.deepcopy(continued[t["instr_id"], to]), "kidnap": {
                "step": step, "from": path[-1], "to": to, "scenario": scenario, "seed": seed}})
    return baseline, out


@dataclass
class _Jump:
    """The ``intervene`` hook of resumed episodes: relocates each to its destination, once, before it acts."""

    to: Mapping[str, str]

    def __post_init__(self):
        self.jumped: set[str] = set()

    def __call__(self, env: BatchEnv, obs: list[Observation]) -> list[Observation]:
        due = [i for i, o in enumerate(obs) if o.instr_id not in self.jumped]
        for i in due:
            env.relocate(i, self.to[obs[i].instr_id])
            self.jumped.add(obs[i].instr_id)
        return env.observations() if due else obs


def kidnap_metrics(trajectories: list[dict], episodes: Sequence[Episode], graphs: Mapping[str, NavGraph]) -> dict:
    """SR, SPL (the jump counted at its geodesic length, as ``evaluate --allow-jumps``), SPL with the jump left out,
    and how many episodes were kidnapped."""
    report = evaluate(trajectories, episodes, graphs, allow_jumps=True)
    by_id = {ep.instr_id: ep for ep in episodes}
    jumps = {t["instr_id"]: t["kidnap"] for t in trajectories if "kidnap" in t}
    spl_without, kidnapped = [], 0
    for iid, sr, tl in zip(report.instr_ids, report.metrics["sr"], report.metrics["tl"]):
        ep, jump = by_id[iid], jumps.get(iid)
        graph = graphs[ep.scan]
        shortest = graph.distances[graph.node(ep.start), graph.node(ep.goal)]
        walked = tl - (graph.distance(jump["from"], jump["to"]) if jump else 0.0)
        spl_without.append(sr * shortest / max(walked, shortest, 0.01))
        kidnapped += jump is not None
    return {"sr": report.summary["sr"], "spl": report.summary["spl"],
            "spl_without_jump": round(100 * float(np.mean(spl_without)), 2), "kidnapped": kidnapped,
            "episodes": len(report.instr_ids)}


def jump_leg(walked: Sequence[int], graph: NavGraph, kidnap: Mapping[str, str]) -> int:
    """Where a kidnapped trajectory (node indices) jumps: the index ``i`` of its leg ``walked[i] -> walked[i + 1]``
    from the kidnap's ``from`` to its ``to``, the first such leg (a kidnap happens once, at step k; a Visited kidnap
    to a neighbour may repeat the leg later as a move)."""
    leap = (graph.node(kidnap["from"]), graph.node(kidnap["to"]))
    for i, leg in enumerate(zip(walked, walked[1:])):
        if leg == leap:
            return i
    raise ValueError(f"the trajectory never goes from {kidnap['from']} to {kidnap['to']}, its kidnap")


def kidnap_outcomes(plain: Sequence[dict], kidnapped: Sequence[dict], episodes: Sequence[Episode],
                    graphs: Mapping[str, NavGraph], success_radius: float = 3.0) -> dict:
    """What one kidnapped run changed, episode by episode, against the same agent without a kidnap: how many
    episodes it turned into failures (``lost``) and into successes (``gained``), and each lost one by what happened
    after the jump: it landed within ``success_radius`` of the goal and walked away (``landed_in_reach``), came
    within it later and ended elsewhere (``reached_later``), or never came within it (``never_in_reach``). The
    first two are stopping decisions: the agent stood where stopping would have succeeded. And for an agent with
    the recovery module, in how many kidnapped episodes it explored at or after the kidnap's step (``explored``),
    and in how many of the same episodes it did so without the kidnap (``explored_without``): whether being
    relocated is what sets the switch off."""
    by_id, before = {ep.instr_id: ep for ep in episodes}, {t["instr_id"]: t for t in plain}
    out = dict.fromkeys(("kidnapped", "lost", "gained", "landed_in_reach", "reached_later", "never_in_reach",
                         "explored", "explored_without"), 0)
    for t in kidnapped:
        if "kidnap" not in t:
            continue
        ep, step = by_id[t["instr_id"]], t["kidnap"]["step"]
        out["explored"] += _explored_from(t, step)
        out["explored_without"] += _explored_from(before[t["instr_id"]], step)
        graph = graphs[ep.scan]
        to_goal = graph.distances[:, graph.node(ep.goal)]
        walked = [graph.node(v) for v, *_ in t["trajectory"]]
        after = walked[jump_leg(walked, graph, t["kidnap"]) + 1:]
        solved_before = to_goal[graph.node(before[t["instr_id"]]["trajectory"][-1][0])] < success_radius
        solved = to_goal[after[-1]] < success_radius
        out["kidnapped"] += 1
        out["gained"] += solved and not solved_before
        if solved_before and not solved:
            out["lost"] += 1
            near = to_goal[after] < success_radius
            out["landed_in_reach" if near[0] else "reached_later" if near.any() else "never_in_reach"] += 1
    return {k: int(v) for k, v in out.items()}


def _explored_from(trajectory: Mapping, step: int) -> bool:
    """Whether the recovery module explored at decision ``step`` or later (its log: ``runner.run_agent``)."""
    return any(e["step"] >= step for e in trajectory.get("recovery", ()))


def kidnap_study(agents: Mapping[str, Callable[[], Agent]], episodes: Sequence[Episode],
                 graphs: Mapping[str, NavGraph], scenarios: Sequence[str] = SCENARIOS, seeds: Sequence[int] = (0, 1, 2),
                 max_steps: int = 15, radius: float = 3.0, progress: bool = True,
                 save: Callable[[str, str, int, list[dict]], None] | None = None) -> dict:
    """Per agent: the baseline and each scenario's change in SR and SPL, mean and spread over the seeds, and the
    wall time of the agent's whole study (baseline and every run, ``kidnap_runs``) in ``seconds``.
    ``save(agent, scenario, seed, trajectories)`` receives each run's trajectories."""
    if not (math.isfinite(radius) and radius >= 0):  # NaN would make every Close kidnap draw from nothing
        raise ValueError(f"radius must be a finite number of metres >= 0, got {radius!r}")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must differ (a seed given twice is counted twice): {list(seeds)}")
    out = {}
    for name, make in agents.items():
        started = time.perf_counter()
        plain, kidnapped = kidnap_runs(make(), episodes, graphs, [(s, seed) for s in scenarios for seed in seeds],
                                       max_steps, radius, progress)
        baseline = kidnap_metrics(plain, episodes, graphs)
        rows = {}
        for scenario in scenarios:
            runs = []
            for seed in seeds:
                if save is not None:
                    save(name, scenario, seed, kidnapped[scenario, seed])
                runs.append({**kidnap_metrics(kidnapped[scenario, seed], episodes, graphs),
                             "outcomes": kidnap_outcomes(plain, kidnapped[scenario, seed], episodes, graphs)})
            d_sr = [r["sr"] - baseline["sr"] for r in runs]
            d_spl = [r["spl"] - baseline["spl"] for r in runs]
            rows[scenario] = {"runs": runs, "d_sr": _spread(d_sr), "d_spl": _spread(d_spl),
                              "d_spl_without_jump": _spread([r["spl_without_jump"] - baseline["spl"] for r in runs]),
                              "kidnapped": [r["kidnapped"] for r in runs],
                              "outcomes": {k: round(float(np.mean([r["outcomes"][k] for r in runs])), 1)
                                           for k in runs[0]["outcomes"]}}
        out[name] = {"baseline": baseline, "scenarios": rows, "seconds": round(time.perf_counter() - started, 1)}
    return out


def _spread(values: Sequence[float]) -> dict:
    return {"mean": round(float(np.mean(values)), 2), "std": round(float(np.std(values)), 2),
            "min": round(float(np.min(values)), 2), "max": round(float(np.max(values)), 2)}


def kidnap_markdown(results: Mapping[str, dict], split: str, seeds: Sequence[int]) -> str:
    scenarios = [s for s in SCENARIOS if any(s in r["scenarios"] for r in results.values())]
    head = "| agent | SR | SPL | " + " | ".join(f"{s}: dSR / dSPL" for s in scenarios) + " |"
    lines = [f"Kidnapping on {split}, seeds {', '.join(map(str, seeds))}: the change in SR / SPL against the same "
             "agent without a kidnap, mean (and spread, min to max) over the seeds.", "", head,
             "|---|---:|---:|" + "---:|" * len(scenarios)]
    for name, r in results.items():
        cells = []
        for s in scenarios:
            d = r["scenarios"][s]
            cells.append(f"{d['d_sr']['mean']:+.2f} ({d['d_sr']['min']:+.1f}..{d['d_sr']['max']:+.1f}) / "
                         f"{d['d_spl']['mean']:+.2f}")
        lines.append(f"| {name} | {r['baseline']['sr']:.2f} | {r['baseline']['spl']:.2f} | " + " | ".join(cells) + " |")
    for name, p in TABLE_III.items():
        lines.append(f"| {name} | {p['sr']} | {p['spl']} | "
                     + " | ".join(f"{p[s][0]:+d} / {p[s][1]:+d}" for s in scenarios) + " |")
    lines += ["", "Episodes kidnapped per run (the others stopped before step k, or had no destination), and SPL "
              "with the jump left out of the path length:", "",
              "| agent | scenario | kidnapped (per seed) | dSPL without the jump |", "|---|---|---|---:|"]
    for name, r in results.items():
        for s in scenarios:
            d = r["scenarios"][s]
            lines.append(f"| {name} | {s} | {', '.join(map(str, d['kidnapped']))} | "
                         f"{d['d_spl_without_jump']['mean']:+.2f} |")
    lines += ["", "What the kidnap changed, episode by episode (mean over the seeds): the episodes it made fail, of "
              "those the agent solved without it, by what happened after the jump (within 3 m of the goal = where "
              "stopping succeeds), and the episodes it made succeed:", "",
              "| agent | scenario | lost | landed within 3 m of the goal, walked away | came within 3 m later, "
              "ended elsewhere | never within 3 m | gained | recovery explored from step k: kidnapped "
              "(without the kidnap) |", "|---|---|---:|---:|---:|---:|---:|---:|"]
    for name, r in results.items():
        for s in scenarios:
            o = r["scenarios"][s]["outcomes"]
            lines.append(f"| {name} | {s} | {o['lost']:.1f} | {o['landed_in_reach']:.1f} | {o['reached_later']:.1f} "
                         f"| {o['never_in_reach']:.1f} | {o['gained']:.1f} | {o['explored']:.1f} "
                         f"({o['explored_without']:.1f}) |")
    timed = ", ".join(f"{name} {r['seconds'] / 60:.1f} min" for name, r in results.items())
    lines += ["", f"Wall time of each agent's study ({len(seeds)} seeds, baseline included): {timed}."]
    return "\n".join(lines)


def close_sweep_table(rows: Sequence[tuple[str, Mapping]]) -> tuple[list[str], dict]:
    """The table of a sweep of switches against Close kidnaps (``results/kidnap_*_sweep.sh``): ``rows`` are (name,
    one agent's entry of a study's ``results``), the planner alone first, whose loss the others are measured
    against. Returns the markdown lines and, per row, its baseline and Close entry."""
    planner = rows[0][1]["scenarios"]["close"]["d_sr"]["mean"]
    lines = ["| agent | SR | SPL | Close: dSR (min..max) | dSPL | loss / planner's | SR kidnapped |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    for name, r in rows:
        base, close = r["baseline"], r["scenarios"]["close"]
        d = close["d_sr"]
        lines.append(f"| {name} | {base['sr']:.2f} | {base['spl']:.2f} | {d['mean']:+.2f} ({d['min']:+.1f}.."
                     f"{d['max']:+.1f}) | {close['d_spl']['mean']:+.2f} | {d['mean'] / planner:.0%} "
                     f"| {base['sr'] + d['mean']:.2f} |")
    return lines, {name: {"baseline": r["baseline"], "close": r["scenarios"]["close"]} for name, r in rows}


def write_close_sweep(stem, what: str, rows: Sequence[tuple[str, Mapping]], best: int, chosen) -> str:
    """Write a sweep that chooses a switch against Close kidnaps on val_seen (``results/kidnap_relocated_sweep/run.sh``,
    ``kidnap_return_sweep/run.sh``): ``stem``.md, ``what`` was swept then ``close_sweep_table`` of ``rows`` (the planner
    alone first) and the chosen row ``rows[best]``; ``stem``.json, the rows and ``chosen``. Returns the markdown."""
    table, rows_json = close_sweep_table(rows)
    planner, episodes = rows[0][1]["scenarios"]["close"]["d_sr"]["mean"], rows[0][1]["baseline"]["episodes"]
    text = "\n".join([
        f"{what} against Close kidnaps on val_seen (seeds 0, 1, 2; {episodes:,} episodes). The loss is against each "
        "agent's own SR without a kidnap; the last column is the SR with the kidnap. The issue's target, a loss at "
        f"most two thirds of the planner's, is {2 * planner / 3:+.2f} SR here.", "", *table, "",
        f"Chosen (the smallest loss): {rows[best][0]}, saved beside the checkpoint."]) + "\n"
    atomic_write(f"{stem}.md", lambda f: f.write(text))
    write_json_atomic(f"{stem}.json", {"val_seen": rows_json, "chosen": chosen}, indent=2)
    return text
