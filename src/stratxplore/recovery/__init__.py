"""StratXplore's recovery module: action memory, scene-object memory, the four frontier scores, frontier
selection and the explore/exploit switch; and, not the paper's, what an agent does once it was moved
(``Relocation``, a wrapper). numpy and the standard library only, so any planner can use it."""

from .action_memory import ActionMemory
from .config import RecoveryConfig, ScoreConfig
from .frontier import FrontierScore, FrontierSelection, select_frontier
from .relocation import Relocation, RelocationConfig
from .scene_memory import SceneObjectMemory
from .switch import Decision, RecoveryModule, StepInput, should_explore

__all__ = ["ActionMemory", "Decision", "FrontierScore", "FrontierSelection", "RecoveryConfig", "RecoveryModule",
           "Relocation", "RelocationConfig", "SceneObjectMemory", "ScoreConfig", "StepInput", "select_frontier",
           "should_explore"]
