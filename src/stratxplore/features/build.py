"""Building the view-feature store for every annotated viewpoint (``stratxplore features build``)."""

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

from ..data.objects import AnnotatedObject, load_objects
from ..data.source import DataSource
from .embeddings import TextEmbedder
from .store import write_view_features
from .view_features import view_features


def cache_root() -> Path:
    return Path(os.environ.get("STRATXPLORE_CACHE") or Path.home() / ".cache" / "stratxplore")


def default_store_path(embedding: str) -> Path:
    return cache_root() / "features" / f"views_{embedding}.h5"


class ObjectVocabulary:
    """Every object name of the annotations, embedded once: ``rows[name]`` indexes ``vectors``."""

    def __init__(self, objects: Mapping[tuple[str, str], Sequence[AnnotatedObject]], embedder: TextEmbedder):
        self.names = sorted({o.name for objs in objects.values() for o in objs})
        self.rows = {n: i for i, n in enumerate(self.names)}
        self.vectors = embedder.embed(self.names)
        self.embedding = embedder.name


def build_view_features(source: DataSource, embedder: TextEmbedder, out: str | os.PathLike,
                        progress: bool = True) -> dict:
    objects = load_objects(source)
    vocab = ObjectVocabulary(objects, embedder)
    by_key = {f"{scan}_{vp}": objs for (scan, vp), objs in objects.items()}
    keys = sorted(by_key)
    written = write_view_features(out, keys, lambda key: view_features(by_key[key], vocab.rows, vocab.vectors),
                                  attrs={"embedding": embedder.name, "dim": int(embedder.dim),
                                         "layout": "36 views x (object embedding, coverage)"}, progress=progress)
    empty = sum(1 for objs in objects.values() if not objs)
    return {"viewpoints": len(objects), "written": written, "resumed": len(keys) - written, "names": len(vocab.names),
            "dim": int(vocab.vectors.shape[1]) + 1, "viewpoints_without_objects": empty, "out": str(out)}



