"""What the recovery agent does once it finds it was moved (``recovery/relocation.py``; not the paper's), chosen for
a checkpoint on kidnaps of the selection split, in two sweeps:

1. how far it walks back (``relocated_return_steps`` N; 0: it does not), by the change in SR after a Close kidnap,
   the kidnap a walk back is for (it lands off the path, near it); the fewest moves of equals;
2. where it walks back (``relocated_return_threshold`` C: only where every candidate's S_conf at the landing is below
   C), at the chosen N, by the mean change in SR over the four kidnaps (a Guiding one lands ahead on the path, where
   walking back costs); the lowest C of equals.

The planner alone is kidnapped beside them, for the table. The baseline without a kidnap is the same for every
setting (a relocation setting acts only once the agent is moved), so a change in SR orders them as the SR does.
"""

import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from ..agents.base import Agent
from ..agents.recovery_agent import load_recovery_settings, save_recovery_settings, split_settings
from ..data.io import read_provenance
from ..data.r2r import Episode
from ..env.graph import NavGraph
from ..recovery import RecoveryConfig
from .kidnap import SCENARIOS, kidnap_study

BY = ("how far it walks back by the change in SR after a Close kidnap (the fewest moves of equals), then where by "
      "the mean change over the four kidnaps (the lowest gate of equals)")


def mean_change(entry: Mapping) -> float:
    """The mean change in SR over the scenarios of one agent's kidnap entry."""
    scenarios = entry["scenarios"]
    return round(sum(s["d_sr"]["mean"] for s in scenarios.values()) / len(scenarios), 2)


def choose_relocation(planner: Callable[[], Agent], wrapped: Callable[[int, float], Agent],
                      episodes: Sequence[Episode], graphs: Mapping[str, NavGraph], steps: Sequence[int],
                      gates: Sequence[float], seeds: Sequence[int], max_steps: int = 15, radius: float = 3.0,
                      progress: bool = True) -> dict:
    """The two sweeps; ``wrapped(N, C)`` makes the recovery agent that walks back at most N moves where every
    S_conf is below C. Returns every row's kidnap entry (baseline and scenarios) and the choice."""
    def kidnapped(make, scenarios) -> dict:
        entry = kidnap_study({"agent": make}, episodes, graphs, scenarios, seeds, max_steps, radius, progress)["agent"]
        return {"baseline": entry["baseline"], "seconds": entry["seconds"],
                "scenarios": {s: {k: v for k, v in d.items() if k != "runs"} for s, d in entry["scenarios"].items()}}

    # Rows in ascending order, and max keeps the first of equals: the fewest moves, then the lowest gate.
    close = [{"return_steps": n, **kidnapped(lambda n=n: wrapped(n, 1.0), ["close"])} for n in sorted(steps)]
    n = max(close, key=lambda r: r["scenarios"]["close"]["d_sr"]["mean"])["return_steps"]
    walk = [] if n == 0 else [{"return_threshold": c, **kidnapped(lambda c=c: wrapped(n, c), list(SCENARIOS))}
                              for c in sorted(gates)]
    gate = max(walk, key=mean_change)["return_threshold"] if walk else 1.0
    return {"planner": kidnapped(planner, list(SCENARIOS)), "close": close, "gates": walk,
            "chosen": {"relocated_return_steps": n, "relocated_return_threshold": gate},
            "episodes": len(episodes), "seeds": list(seeds), "by": BY}


def save_relocation(checkpoint: str | os.PathLike, chosen: Mapping[str, object], chosen_on: str, by: str) -> Path:
    """Write the ``relocated_*`` settings ``chosen`` into the checkpoint's switch settings (section ``recovery``),
    the switch itself and how it was chosen kept as they are."""
    own, relocation = split_settings(load_recovery_settings(checkpoint))
    relocation = split_settings({**relocation.names(), **chosen})[1]
    provenance = {**read_provenance(checkpoint, "recovery"), "relocated_chosen_on": chosen_on, "relocated_by": by}
    return save_recovery_settings(checkpoint, RecoveryConfig(**own), relocation, **provenance)


def relocation_markdown(result: Mapping) -> str:
    split, chosen, planner = result["chosen_on"], result["chosen"], result["planner"]
    n, gate = chosen["relocated_return_steps"], chosen["relocated_return_threshold"]
    lines = [f"What stratxplore does once kidnapped, chosen on {split} kidnaps ({result['episodes']} episodes, seeds "
             f"{', '.join(map(str, result['seeds']))}; the change in SR against the same agent without a kidnap, "
             f"mean over the seeds): **{_walk(n)}**"
             + (f", where every S_conf at the landing is below **{gate}**." if n else "."),
             f"Chosen by {result['by']}.", "",
             "1. How far it walks back, after a Close kidnap:", "",
             "| agent | SR | Close: dSR (min..max) | dSPL | SR kidnapped |", "|---|---:|---:|---:|---:|"]
    rows = [("neural (the planner alone)", planner)] + [
        (f"stratxplore, {_walk(r['return_steps'])}" + (" (chosen)" if r["return_steps"] == n else ""), r)
        for r in result["close"]]
    for name, r in rows:
        d = r["scenarios"]["close"]["d_sr"]
        lines.append(f"| {name} | {r['baseline']['sr']:.2f} | {d['mean']:+.2f} ({d['min']:+.1f}..{d['max']:+.1f}) | "
                     f"{r['scenarios']['close']['d_spl']['mean']:+.2f} | {r['baseline']['sr'] + d['mean']:.2f} |")
    if result["gates"]:
        lines += ["", f"2. Where it walks back ({_walk(n)}), every kidnap:", "",
                  "| agent | SR | " + " | ".join(SCENARIOS) + " | mean |",
                  "|---|---:|" + "---:|" * (len(SCENARIOS) + 1)]
        rows = [("neural (the planner alone)", planner)] + [
            (f"stratxplore, where every S_conf < {r['return_threshold']}"
             + (" (chosen)" if r["return_threshold"] == gate else ""), r) for r in result["gates"]]
        for name, r in rows:
            lines.append(f"| {name} | {r['baseline']['sr']:.2f} | "
                         + " | ".join(f"{r['scenarios'][s]['d_sr']['mean']:+.2f}" for s in SCENARIOS)
                         + f" | {mean_change(r):+.2f} |")
    minutes = (planner["seconds"] + sum(r["seconds"] for r in result["close"] + result["gates"])) / 60
    lines += ["", f"Wall time: {minutes:.1f} min."]
    return "\n".join(lines)


def _walk(steps: int) -> str:
    return "no walk back" if steps == 0 else f"walk back at most {steps} move{'' if steps == 1 else 's'}"
