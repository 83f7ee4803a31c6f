"""Does the recovery confidence know when the agent is off course? Over the greedy rollouts of a planner: the ROC
AUC of the largest candidate confidence as a detector of being on course, a reliability curve, how often every
candidate falls below each threshold, and the threshold that best flags "off course" (F1)."""

import math

import numpy as np
from scipy.stats import rankdata

from ..data.io import atomic_write
from .step_log import Step, greedy_steps, split_sample

THRESHOLDS = tuple(round(t, 2) for t in np.arange(0.05, 1.0, 0.05))


def roc_auc(scores: np.ndarray, positive: np.ndarray) -> float:
    """P(score of a random positive > score of a random negative), ties counting one half (Mann-Whitney U)."""
    scores, positive = np.asarray(scores, float), np.asarray(positive, bool)
    n_pos, n_neg = int(positive.sum()), int((~positive).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    ranks = rankdata(scores)
    return float((ranks[positive].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def reliability(scores: np.ndarray, positive: np.ndarray, bins: int = 10) -> list[dict]:
    """Per confidence bin: its range, how many steps fell in it, their mean confidence and the share on course."""
    edges = np.linspace(0, 1, bins + 1)
    which = np.clip(np.digitize(scores, edges[1:-1]), 0, bins - 1)
    rows = []
    for b in range(bins):
        sel = which == b
        rows.append({"low": round(float(edges[b]), 2), "high": round(float(edges[b + 1]), 2), "steps": int(sel.sum()),
                     "mean_confidence": round(float(scores[sel].mean()), 4) if sel.any() else None,
                     "on_course": round(float(positive[sel].mean()), 4) if sel.any() else None})
    return rows


def off_course_f1(scores: np.ndarray, off: np.ndarray, threshold: float) -> float:
    """F1 of "off course" predicted as: every candidate below ``threshold``."""
    flagged = scores < threshold
    tp = int((flagged & off).sum())
    return 2 * tp / max(int(flagged.sum()) + int(off.sum()), 1)


def confidence_study(steps: list[Step]) -> dict:
    usable = [s for s in steps if np.isfinite(s.max_confidence)]
    scores = np.array([s.max_confidence for s in usable])
    on = np.array([not s.off_course for s in usable])
    below = {str(t): round(float((scores < t).mean()), 4) for t in THRESHOLDS}
    f1 = {t: off_course_f1(scores, ~on, t) for t in THRESHOLDS}
    best = max(f1, key=f1.get)
    auc = roc_auc(scores, on)
    return {"steps": len(usable), "off_course_share": round(float((~on).mean()), 4),
            "auc_on_course": None if math.isnan(auc) else round(auc, 4), "reliability": reliability(scores, on),
            "share_all_candidates_below": below, "best_threshold": best, "best_f1_off_course": round(f1[best], 4)}


def confidence_summary(result: dict, title: str) -> str:
    lines = [f"## {title}", "",
             f"{result['steps']} steps, {100 * result['off_course_share']:.1f}% off course (> 3 m from the reference "
             "not yet passed)", "",
             f"ROC AUC of the largest candidate confidence as a detector of being on course: {result['auc_on_course']}",
             f"threshold with the best F1 for off course: {result['best_threshold']} "
             f"(F1 {result['best_f1_off_course']})", "",
             "| confidence | steps | mean confidence | on course |", "|---|---|---|---|"]
    for row in result["reliability"]:
        lines.append(f"| {row['low']:.1f}-{row['high']:.1f} | {row['steps']} | {row['mean_confidence']} | "
                     f"{row['on_course']} |")
    lines += ["", "| threshold | " + " | ".join(result["share_all_candidates_below"]) + " |",
              "|---" * (1 + len(result["share_all_candidates_below"])) + "|",
              "| steps with every candidate below | " + " | ".join(
                  f"{v:.3f}" for v in result["share_all_candidates_below"].values()) + " |"]
    return "\n".join(lines)


def reliability_figure(result: dict, title: str):
    """The reliability curve of ``confidence_study``'s result (the bins with steps), a matplotlib figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in result["reliability"] if r["steps"]]
    fig, ax = plt.subplots(figsize=(4.5, 4))
    ax.plot([0, 1], [0, 1], color="grey", lw=0.8, ls="--")
    ax.plot([r["mean_confidence"] for r in rows], [r["on_course"] for r in rows], marker="o")
    # the AUC on a line of its own: beside the split's name it ran past the figure's edge
    ax.set(xlabel="largest candidate confidence", ylabel="share of steps on course", xlim=(0, 1), ylim=(0, 1),
           title=f"{title}\nROC AUC {result['auc_on_course']}")
    fig.tight_layout()
    return fig


def reliability_png(result: dict, path, title: str) -> None:
    import matplotlib.pyplot as plt

    fig = reliability_figure(result, title)
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=120), binary=True)
    plt.close(fig)


def run_confidence_study(policy, split: str, source, graphs, episodes: int | None = None, max_steps: int = 15,
                         progress: bool = True) -> dict:
    """The study of a planner (a ``NeuralPolicy``) on (a fixed sample of) a split, acting greedily."""
    sample = split_sample(source, graphs, split, episodes)
    return confidence_study(greedy_steps(policy, sample, graphs, max_steps, progress=progress))
