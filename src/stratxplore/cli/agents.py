"""The flags that say how a command's agents are made (``agents.factory.AgentOptions``), declared once for every
command that runs agents: the planner's (``--checkpoint``, ``--features``, ``--device``, ``--planner KEY=VALUE``),
the heuristic's (``--embedding``, ``--seed``) and the recovery switch's (``--paper-switch``, ``--switch
KEY=VALUE``, ``--released-variant``). KEY=VALUE settings are typed by the config that holds them."""

import argparse
from dataclasses import fields

from ..agents.factory import AgentOptions, PlannerOptions
from ..agents.recovery_agent import SWITCH_FIELDS, switch_value
from ..data.fields import coerce
from ..features.embeddings import EMBEDDINGS
from ..recovery import RecoveryConfig
from .options import device, key_values, readable_file, seed

PLANNER_FIELDS = tuple(f.name for f in fields(PlannerOptions))


def _planner_value(name: str, value):
    value = coerce(PlannerOptions, name, value)
    PlannerOptions(**{name: value})  # checked as the options check it
    return value


def add_agent_args(p: argparse.ArgumentParser, uses=("planner", "heuristic", "switch"),
                   saved_switch: bool = True) -> None:
    """The flags of the agents a command ``uses``; ``saved_switch`` False: it never runs a switch chosen before, so
    there is no ``--paper-switch`` to start from the paper's instead."""
    if "planner" in uses:
        g = p.add_argument_group("planner")
        g.add_argument("--checkpoint", type=readable_file, help="trained planner of the neural and stratxplore "
                                                                 "agents")
        g.add_argument("--features", type=readable_file,
                       help="HDF5 view features in the DUET layout (keys {scan}_{viewpoint}, (36, D)) for the "
                            "planner, instead of the object features")
        g.add_argument("--device", type=device, default="cpu", help="cpu, or cuda / cuda:N")
        g.add_argument("--planner", type=key_values(PLANNER_FIELDS, _planner_value), nargs="+", action="extend",
                       default=[], metavar="KEY=VALUE",
                       help="how the planner acts: stop_at_best=true (DUET's end: an episode that reaches the move "
                            "budget ends at the visited node where its stop probability was highest), "
                            "mirror_ensemble=true (each step scored as it is and reflected left to right, "
                            "averaged), opening_prior=BETA (at the first step, the probability of each candidate "
                            "times exp(BETA cos(its heading - the heading the instruction's opening names)); 0: "
                            "none; default: the BETA saved beside the checkpoint, 0 if none was)")
    if "heuristic" in uses:
        g = p.add_argument_group("heuristic")
        g.add_argument("--embedding", choices=EMBEDDINGS, default="minilm",
                       help="object and landmark embedding of the heuristic and the recovery module")
        g.add_argument("--seed", type=seed, default=0, help="seed of the random agent and of the heuristic's "
                                                            "calibration sample")
    if "switch" in uses:
        g = p.add_argument_group("recovery switch", "default: the one chosen by `study calibrate` and `study switch` "
                                                    "(stratxplore: saved beside its checkpoint; "
                                                    "heuristic+recovery: HEURISTIC_SWITCH)")
        if saved_switch:
            g.add_argument("--paper-switch", action="store_true",
                           help="start from the paper's switch (c_thresh 0.5 over every candidate, the best S) "
                                "instead")
        g.add_argument("--switch", type=key_values(SWITCH_FIELDS, switch_value), nargs="+", action="extend",
                       default=[], metavar="KEY=VALUE",
                       help="override a switch setting, typed as RecoveryConfig and RelocationConfig hold it "
                            "(docs/recovery.md): " + ", ".join(SWITCH_FIELDS) + "; e.g. confidence_threshold=0.3 "
                            "frontier_choice=nearest max_explorations=none")
        g.add_argument("--released-variant", action="store_true",
                       help="recovery with every difference of the authors' released code (docs/recovery.md)")


def agent_options(args: argparse.Namespace, dataset: str = "r2r", max_steps: int = 15,
                  recovery: bool = False) -> AgentOptions:
    """The ``AgentOptions`` of the flags ``add_agent_args`` declared (the absent ones at their defaults)."""
    defaults = AgentOptions()
    released = getattr(args, "released_variant", False)
    return AgentOptions(
        seed=getattr(args, "seed", defaults.seed), embedding=getattr(args, "embedding", defaults.embedding),
        checkpoint=getattr(args, "checkpoint", None), features=getattr(args, "features", None),
        device=getattr(args, "device", "cpu"), planner=PlannerOptions(**dict(getattr(args, "planner", []))),
        max_steps=max_steps, recovery=recovery,
        recovery_config=RecoveryConfig.released() if released else RecoveryConfig(),
        chosen_switch=not getattr(args, "paper_switch", False), dataset=dataset,
        switch=dict(getattr(args, "switch", [])))
