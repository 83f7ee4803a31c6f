"""Landmark entities: the ordered objects and rooms an instruction mentions (the paper's ``K_entities``).

Matching is against the object vocabulary of the annotations plus the Matterport3D region types (bedroom,
kitchen, hallway, stairs, ...) and the structures instructions steer by (door, wall, window, ...). Tokens are
lower-cased words; plurals are reduced by rule (``chairs`` -> ``chair``, ``shelves`` -> ``shelf``); the longest
phrase wins (``dining table`` over ``table``); ``<noun> room`` is a room (``laundry room``, ``pool room``). Words
that are usually verbs in instructions (``step``, ``stand``, ``head``, ...) count only after a determiner or a
number (``the steps``, ``two steps``); a material before another entity is its modifier (``glass door``);
generic names (``object``, ``decoration``, ``room``) never count.
"""

import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

# Matterport3D region categories, and the places instructions name.
ROOM_TYPES = (
    "bathroom", "bedroom", "closet", "dining room", "entryway", "entry", "entrance", "foyer", "lobby", "family room",
    "garage", "hallway", "hall", "corridor", "library", "laundry room", "mudroom", "kitchen", "living room",
    "meeting room", "conference room", "lounge", "office", "porch", "terrace", "deck", "patio", "balcony",
    "game room", "recreation room", "stairs", "staircase", "stairway", "toilet", "utility room", "tv room", "gym",
    "workout room", "bar", "classroom", "spa", "sauna", "yard", "garden", "pool", "landing", "den", "study",
    "basement", "attic", "nursery",
)
STRUCTURES = ("door", "doorway", "wall", "window", "stair", "step", "gate", "archway", "arch", "pillar", "column",
              "railing", "fireplace")
GENERIC = {"object", "objects", "decoration", "decorative object", "decor", "clutter", "misc", "unknown", "stuff",
           "thing", "item", "room", "area", "floor", "ceiling", "side", "end", "top", "bottom", "front", "back",
           "middle", "corner", "center", "centre", "left", "right", "way", "house", "case", "figure", "panel",
           "board", "frame", "post", "part", "handle"}
VERB_LIKE = {"step", "steps", "stand", "head", "light", "exit", "turn", "stop", "wait", "walk", "go", "enter",
             "pass", "face", "bear", "bar", "seat", "stair", "cross"}
MATERIALS = {"wood", "wooden", "glass", "metal", "stone", "marble", "brick", "leather", "plastic", "tile",
             "concrete", "steel", "iron", "wicker"}  # modifiers when another entity follows ("glass door")
DETERMINERS = {"the", "a", "an", "this", "that", "these", "those", "two", "three", "four", "five", "few", "some",
               "of", "first", "second", "third", "last", "next", "small", "large", "big", "wooden", "white", "black"}
NOT_ROOM = DETERMINERS | {"next", "empty", "inside", "same", "other", "main", "open", "adjacent", "little",
                          "another", "each", "which", "its", "your", "dark", "new", "far"}
MAX_WORDS = 4


def singular(word: str) -> str:
    """A plural reduced by rule; unchanged when it does not look plural."""
    if len(word) > 4 and word.endswith("ies"):
        return word[:-3] + "y"
    if len(word) > 4 and word.endswith("ves"):
        return word[:-3] + "f"
    if len(word) > 3 and word.endswith(("ches", "shes", "sses", "xes")):
        return word[:-2]
    if len(word) > 3 and word.endswith("s") and not word.endswith(("ss", "us", "is")):
        return word[:-1]
    return word


@dataclass(frozen=True)
class Entity:
    phrase: str  # canonical vocabulary phrase
    start: int  # word index in the instruction
    text: str  # the words as written


class EntityExtractor:
    def __init__(self, object_names: Iterable[str]):
        vocab = {n.lower().strip() for n in object_names} | set(ROOM_TYPES) | set(STRUCTURES)
        vocab = {n for n in vocab if n and n not in GENERIC and re.fullmatch(r"[a-z ]+", n)}
        # Canonical form: a plural entry maps to its singular when that is in the vocabulary too
        # ("books" -> "book"); "stairs" stays, it is a region type.
        self.canonical = {n: (singular(n) if singular(n) in vocab and n not in ROOM_TYPES else n) for n in vocab}

    def __call__(self, text: str) -> list[Entity]:
        words = re.findall(r"[a-z]+", text.lower())
        out, i = [], 0
        while i < len(words):
            hit = self._match(words, i)
            if hit is None:
                i += 1
                continue
            phrase, n = hit
            out.append(Entity(phrase, i, " ".join(words[i:i + n])))
            i += n
        return out

    def phrases(self, text: str) -> list[str]:
        return [e.phrase for e in self(text)]

    def _match(self, words: list[str], i: int) -> tuple[str, int] | None:
        for n in range(min(MAX_WORDS, len(words) - i), 0, -1):
            if n == 1 and self._is_room(words, i):  # "locker room" before "locker"
                return f"{words[i]} room", 2
            span = words[i:i + n]
            for cand in (" ".join(span), " ".join(span[:-1] + [singular(span[-1])])):
                if cand in self.canonical:
                    if n == 1 and span[0] in VERB_LIKE and (i == 0 or words[i - 1] not in DETERMINERS):
                        continue
                    if n == 1 and span[0] in MATERIALS and self._match(words, i + 1) is not None:
                        continue
                    return self.canonical[cand], n
        return None

    @staticmethod
    def _is_room(words: list[str], i: int) -> bool:
        return (i + 1 < len(words) and words[i + 1] in ("room", "rooms") and words[i] not in NOT_ROOM
                and words[i] not in GENERIC and len(words[i]) > 2)


def entity_vectors(phrases: Sequence[str], embedder) -> np.ndarray:
    """(len(phrases), D) embeddings of the entities, in instruction order: ``K_entities``."""
    return embedder.embed(list(phrases))


def precision_recall(predicted: Sequence[Sequence[str]], gold: Sequence[Sequence[str]],
                     head_only: bool = False) -> tuple[float, float]:
    """Micro precision and recall of multiset matches, over instructions. With ``head_only`` two phrases match
    when their last words do (``kitchen table`` ~ ``table``)."""
    tp = n_pred = n_gold = 0
    for p, g in zip(predicted, gold, strict=True):
        key = (lambda s: s.split()[-1]) if head_only else (lambda s: s)
        remaining = [key(x) for x in g]
        for x in p:
            if key(x) in remaining:
                remaining.remove(key(x))
                tp += 1
        n_pred, n_gold = n_pred + len(p), n_gold + len(g)
    return tp / max(n_pred, 1), tp / max(n_gold, 1)
