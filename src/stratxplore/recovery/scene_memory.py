"""Scene-object memory: a buffer of the knowledge vectors the agent has found novel.

At each step the current viewpoint's knowledge vector K enters the buffer only if it is novel against what the
buffer already holds: ``S_novel(K, sum M) > novelty_gate`` (2, i.e. a cosine below 0.5). The buffer keeps its running
sum, which is all the novelty scores need.
"""

import numpy as np

from .scores import novelty_score


class SceneObjectMemory:
    def __init__(self, dim: int, novelty_gate: float = 2.0, novelty_cap: float = 10.0):
        self.novelty_gate, self.novelty_cap = novelty_gate, novelty_cap
        self.vectors: list[np.ndarray] = []
        self.total = np.zeros(dim)

    def __len__(self) -> int:
        return len(self.vectors)

    def novelty(self, k: np.ndarray) -> float:
        """S_novel of ``k`` against the buffer (``k`` itself not included)."""
        return novelty_score(k, self.total, self.novelty_cap)

    def update(self, k: np.ndarray) -> bool:
        """Admit ``k`` if it is novel; returns whether it was admitted. A zero vector never is."""
        if np.any(k) and self.novelty(k) > self.novelty_gate:
            k = np.asarray(k, dtype=float)
            self.vectors.append(k)
            self.total = self.total + k
            return True
        return False
