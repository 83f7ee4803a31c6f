"""R2R / R4R navigation metrics, as the standard evaluation code computes them.

``d`` is the geodesic distance on the scan's graph, ``P`` the predicted trajectory (every node it passed),
``R`` the reference path, ``g = R[-1]`` the goal, ``threshold`` the success radius (3 m):

- TL   = sum of d(P[k], P[k+1])                      trajectory length
- NE   = d(P[-1], g)                                 navigation error
- SR   = [NE < threshold]                            success
- OSR  = [min_k d(P[k], g) < threshold]              oracle success
- SPL  = SR * l / max(TL, l, 0.01), l = d(R[0], g) (``spl_reference="shortest"``, the standard definition), or
         l = L(R), the reference path's length (``"path"``, as DUET's evaluator computes it)
- nDTW = exp(-DTW(P, R) / (|R| * threshold)), DTW with cost d and steps (1,0), (0,1), (1,1)
- SDTW = SR * nDTW
- CLS  = PC * LS, PC = mean_r exp(-min_p d(r, p) / threshold), EPL = PC * L(R), LS = EPL / (EPL + |EPL - TL|)

``L(R)`` is the reference's length measured like TL. When ``EPL + |EPL - TL|`` is 0 (a zero-length reference
followed exactly) LS is taken as 1: the prediction is exactly as long as expected. A jump between non-adjacent
nodes counts its geodesic distance, as every evaluator that sums ``d`` does.

``episode_metrics`` is the definition in plain Python; ``batch_metrics`` computes the same numbers for many
episodes at once (numpy, vectorised over episodes) and is what the evaluator uses.
"""

import itertools
import math
from collections.abc import Sequence

import numpy as np

SUCCESS_DISTANCE = 3.0
SPL_REFERENCES = ("shortest", "path")
METRICS = ("tl", "ne", "sr", "osr", "spl", "ndtw", "sdtw", "cls")
RATES = ("sr", "osr", "spl", "ndtw", "sdtw", "cls")  # reported as percentages


def episode_metrics(dist: np.ndarray, pred: Sequence[int], ref: Sequence[int],
                    threshold: float = SUCCESS_DISTANCE, spl_reference: str = "shortest") -> dict[str, float]:
    """All metrics of one episode; ``dist`` is the scan's (N, N) geodesic table, paths are node indices."""
    _check_spl_reference(spl_reference)
    goal = ref[-1]
    tl = sum(dist[a, b] for a, b in zip(pred[:-1], pred[1:]))
    ne = dist[pred[-1], goal]
    sr = float(ne < threshold)
    osr = float(min(dist[p, goal] for p in pred) < threshold)
    ref_length = sum(dist[a, b] for a, b in zip(ref[:-1], ref[1:]))
    shortest = dist[ref[0], goal] if spl_reference == "shortest" else ref_length
    spl = sr * shortest / max(tl, shortest, 0.01)

    dtw = [[math.inf] * (len(ref) + 1) for _ in range(len(pred) + 1)]
    dtw[0][0] = 0.0
    for i, p in enumerate(pred, 1):
        for j, r in enumerate(ref, 1):
            dtw[i][j] = dist[p, r] + min(dtw[i - 1][j], dtw[i][j - 1], dtw[i - 1][j - 1])
    ndtw = math.exp(-dtw[-1][-1] / (len(ref) * threshold))

    pc = sum(math.exp(-min(dist[r, p] for p in pred) / threshold) for r in ref) / len(ref)
    epl = pc * ref_length
    denom = epl + abs(epl - tl)
    ls = epl / denom if denom > 0 else 1.0
    return {"tl": float(tl), "ne": float(ne), "sr": sr, "osr": osr, "spl": float(spl),
            "ndtw": ndtw, "sdtw": sr * ndtw, "cls": pc * ls}


def batch_metrics(dists: Sequence[np.ndarray], preds: Sequence[Sequence[int]], refs: Sequence[Sequence[int]],
                  threshold: float = SUCCESS_DISTANCE, chunk: int = 4096,
                  spl_reference: str = "shortest") -> dict[str, np.ndarray]:
    """Per-episode metrics for many episodes; episode e uses the table ``dists[e]`` (shared tables are fine)."""
    _check_spl_reference(spl_reference)
    n = len(preds)
    out = {k: np.empty(n) for k in METRICS}
    if n == 0:
        return out
    # One flat array holds every distinct table; episode e reads d(a, b) at base[e] + a * size[e] + b.
    tables, slot = [], {}
    for d in dists:
        if id(d) not in slot:
            slot[id(d)] = len(tables)
            tables.append(d)
    sizes = np.array([t.shape[0] for t in tables])
    offsets = np.concatenate([[0], np.cumsum(sizes**2)[:-1]])
    flat = np.concatenate([t.ravel() for t in tables])
    which = np.array([slot[id(d)] for d in dists])
    base, size = offsets[which], sizes[which]
    # Episodes of similar size share a chunk, so padding wastes little.
    order = np.array(sorted(range(n), key=lambda e: (len(preds[e]), len(refs[e]))))
    for start in range(0, n, chunk):
        idx = order[start:start + chunk]
        part = _chunk_metrics(flat, base[idx, None], size[idx, None], [preds[e] for e in idx],
                              [refs[e] for e in idx], threshold, spl_reference)
        for k in METRICS:
            out[k][idx] = part[k]
    return out


def _check_spl_reference(name: str) -> None:
    if name not in SPL_REFERENCES:
        raise ValueError(f"unknown SPL reference {name!r} (known: {', '.join(SPL_REFERENCES)})")


def _chunk_metrics(flat, base, size, preds, refs, threshold, spl_reference):
    e = len(preds)
    P, lp = _padded(preds)  # (E, Lp), (E,)
    R, lr = _padded(refs)  # (E, Lr), (E,)
    width_r = R.shape[1]

    def gather(a, b):  # d(a, b) elementwise for (E, k) index arrays
        return flat[base + a * size + b]

    rows = np.arange(e)
    goal = R[rows, lr - 1]
    tl = gather(P[:, :-1], P[:, 1:]).sum(axis=1)
    ne = gather(P[rows, lp - 1][:, None], goal[:, None])[:, 0]
    sr = (ne < threshold).astype(float)
    osr = (gather(P, np.broadcast_to(goal[:, None], P.shape)).min(axis=1) < threshold).astype(float)
    ref_length = gather(R[:, :-1], R[:, 1:]).sum(axis=1)
    shortest = gather(R[:, :1], goal[:, None])[:, 0] if spl_reference == "shortest" else ref_length
    spl = sr * shortest / np.maximum(np.maximum(tl, shortest), 0.01)

    cost = flat[base[:, :, None] + P[:, :, None] * size[:, :, None] + R[:, None, :]]  # (E, Lp, Lr)
    dtw = _dtw(cost)[rows, lp, lr]
    ndtw = np.exp(-dtw / (lr * threshold))

    ref_mask = np.arange(width_r)[None, :] < lr[:, None]
    pc = (np.exp(-cost.min(axis=1) / threshold) * ref_mask).sum(axis=1) / lr
    epl = pc * ref_length
    denom = epl + np.abs(epl - tl)
    ls = np.divide(epl, denom, out=np.ones_like(epl), where=denom > 0)
    return {"tl": tl, "ne": ne, "sr": sr, "osr": osr, "spl": spl, "ndtw": ndtw, "sdtw": sr * ndtw, "cls": pc * ls}


def _padded(paths) -> tuple[np.ndarray, np.ndarray]:
    """Paths as one (E, max length) array, each padded by repeating its last node (which adds zero length
    and changes no minimum), and their lengths."""
    lengths = np.fromiter(map(len, paths), dtype=np.int64, count=len(paths))
    flat = np.fromiter(itertools.chain.from_iterable(paths), dtype=np.int64, count=int(lengths.sum()))
    starts = np.cumsum(lengths) - lengths
    cols = np.minimum(np.arange(lengths.max())[None, :], lengths[:, None] - 1)
    return flat[starts[:, None] + cols], lengths


def _dtw(cost: np.ndarray) -> np.ndarray:
    """Cumulative DTW tables (E, Lp + 1, Lr + 1) for a batch of cost matrices (E, Lp, Lr)."""
    e, lp, lr = cost.shape
    acc = np.full((e, lp + 1, lr + 1), np.inf)
    acc[:, 0, 0] = 0.0
    for i in range(1, lp + 1):
        # The diagonal and vertical predecessors come from the finished row above, all at once;
        # only the horizontal one runs along the row.
        from_above = np.minimum(acc[:, i - 1, 1:], acc[:, i - 1, :-1])
        row = acc[:, i]
        for j in range(1, lr + 1):
            row[:, j] = cost[:, i - 1, j - 1] + np.minimum(from_above[:, j - 1], row[:, j - 1])
    return acc


def summarize(per_episode: dict[str, np.ndarray]) -> dict[str, float]:
    """Means over episodes; rates as percentages, TL and NE in metres."""
    n = len(per_episode["tl"])
    out = {k: float(per_episode[k].mean() * (100 if k in RATES else 1)) if n else math.nan for k in METRICS}
    out["episodes"] = n
    return out
