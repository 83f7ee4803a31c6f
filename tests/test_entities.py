import pytest

from labelled_entities import HELD_OUT, LABELS
from stratxplore.data.objects import load_objects
from stratxplore.data.r2r import load_episodes
from stratxplore.features.entities import EntityExtractor, entity_vectors, precision_recall, singular


@pytest.fixture(scope="module")
def extractor(source):
    return EntityExtractor({o.name for objs in load_objects(source).values() for o in objs})


@pytest.mark.parametrize("split, labels", [("val_seen", LABELS), ("val_unseen", HELD_OUT)])
def test_precision_and_recall_on_hand_labelled_instructions(source, extractor, split, labels):
    episodes = {e.instr_id: e for e in load_episodes(source, split)}
    predicted = [extractor.phrases(episodes[k].instruction) for k in labels]
    precision, recall = precision_recall(predicted, list(labels.values()))
    print(f"{split}: {len(labels)} instructions, precision {precision:.3f}, recall {recall:.3f}")
    assert precision >= 0.9 and recall >= 0.9


def test_rules(extractor):
    assert extractor.phrases("Walk past the chairs and the dining table, then up the stairs.") == \
        ["chair", "dining table", "stairs"]
    assert extractor.phrases("Step into the laundry room and stand by the washing machine.") == \
        ["laundry room", "washing machine"]
    assert extractor.phrases("Go down two steps to the glass door.") == ["step", "door"]
    assert extractor.phrases("Wait in the locker room.") == ["locker room"]
    assert extractor.phrases("Turn left and stop.") == []
    assert [e.start for e in extractor("Walk to the bed then the lamp")] == [3, 6]
    assert [singular(w) for w in ("shelves", "benches", "stories", "glass", "bus")] == \
        ["shelf", "bench", "story", "glass", "bus"]


def test_precision_recall_counts():
    assert precision_recall([["a", "b", "b"]], [["b", "c"]]) == (1 / 3, 1 / 2)
    assert precision_recall([["kitchen table"]], [["table"]], head_only=True) == (1, 1)


def test_entity_embeddings_keep_order(minilm, extractor):
    phrases = extractor.phrases("Walk past the toilet into the kitchen")
    vectors = entity_vectors(phrases, minilm)
    assert vectors.shape == (2, 384) and vectors[0] @ minilm.embed(["toilet"])[0] == pytest.approx(1, abs=1e-5)
    assert entity_vectors([], minilm).shape == (0, 384)
