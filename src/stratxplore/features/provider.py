"""Per-viewpoint observations built from the object annotations, on demand and cached: view features, direction
knowledge vectors, and each instruction's landmark entities."""

from functools import lru_cache

import numpy as np

from ..data.objects import load_objects
from ..data.source import DataSource
from .build import ObjectVocabulary
from .embeddings import TextEmbedder
from .entities import EntityExtractor
from .knowledge import TOP_K, direction_knowledge
from .view_features import view_features


class ObjectObservations:
    def __init__(self, source: DataSource, embedder: TextEmbedder, top_k: int = TOP_K):
        self.objects = load_objects(source)
        self.embedder = embedder
        self.vocab = ObjectVocabulary(self.objects, embedder)
        self.extractor = EntityExtractor(self.vocab.names)
        self.dim = int(self.vocab.vectors.shape[1])
        self.top_k = top_k
        self.views = lru_cache(maxsize=4096)(self._views)
        self.knowledge = lru_cache(maxsize=4096)(self._knowledge)
        self.entities = lru_cache(maxsize=8192)(self._entities)

    def _views(self, scan: str, viewpoint: str) -> np.ndarray:
        """(36, D + 1): area-weighted object embedding per view, then coverage."""
        return view_features(self.objects.get((scan, viewpoint), []), self.vocab.rows, self.vocab.vectors)

    def _knowledge(self, scan: str, viewpoint: str) -> np.ndarray:
        """(36, D): per direction, the sum of its top-K objects' embeddings."""
        return direction_knowledge(self.objects.get((scan, viewpoint), []), self.vocab.rows, self.vocab.vectors,
                                   self.top_k)

    def _entities(self, instruction: str) -> tuple[tuple[str, ...], np.ndarray]:
        """The instruction's landmark phrases, in order, and their (m, D) embeddings."""
        phrases = tuple(self.extractor.phrases(instruction))
        vectors = self.embedder.embed(list(phrases)) if phrases else np.zeros((0, self.dim), np.float32)
        return phrases, vectors
