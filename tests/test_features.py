import json
import math

import h5py
import numpy as np
import pytest

from stratxplore.data.errors import DataError
from stratxplore.data.objects import AnnotatedObject, load_objects
from stratxplore.data.tokenizer import SEP_ID, WordPieceTokenizer, encode_split
from stratxplore.features.build import ObjectVocabulary
from stratxplore.features.embeddings import CachedEmbedder, GloVeEmbedder
from stratxplore.features.knowledge import direction_knowledge, frontier_knowledge, visited_knowledge
from stratxplore.features.store import (
    FeatureStore,
    PatchFeatureStore,
    completed_keys,
    done_path,
    partial_path,
    write_view_features,
)
from stratxplore.features.view_features import IMAGE_AREA, node_feature, view_features

TOILET_VP = ("17DRP5sb8fy", "00ebbf3782c64d74aaf7dd39cd561175")


@pytest.fixture(scope="module")
def objects(source):
    return load_objects(source)


@pytest.fixture(scope="module")
def vocab(objects, minilm):
    return ObjectVocabulary(objects, minilm)


def test_tokenizer_ids_and_truncation():
    tok = WordPieceTokenizer()
    assert tok.encode("hello world") == [101, 7592, 2088, 102]
    assert tok.vocab_size == 30522
    long = tok.encode("walk " * 50, max_length=10)
    assert len(long) == 10 and long[-1] == SEP_ID
    enc = encode_split([{"instructions": ["hello world", "Walk past the kitchen."]}], tok)
    assert enc[0]["instr_encodings"][0] == [101, 7592, 2088, 102] and enc[0]["instructions"][0] == "hello world"


def test_minilm_matches_the_sentence_encoder_geometry(minilm):
    v = minilm.embed(["toilet", "bathroom", "kitchen cabinet", "toilet"])
    assert v.shape == (4, 384) and np.allclose(np.linalg.norm(v, axis=1), 1, atol=1e-5)
    assert np.allclose(v[0], v[3]) and v[0] @ v[1] > v[0] @ v[2]


def test_glove_backend_and_unknown_words(tmp_path):
    glove = CachedEmbedder(GloVeEmbedder(), tmp_path)
    v = glove.embed(["toilet", "bath cabinet", "qzxv"])
    assert v.shape == (3, 50) and np.linalg.norm(v[0]) == pytest.approx(1, abs=1e-5)
    assert not v[2].any()  # no known word: the zero vector


def test_embedding_cache_computes_each_text_once(tmp_path):
    class Counting:
        name, dim, calls = "count", 2, []

        def embed(self, texts):
            self.calls.append(list(texts))
            return np.array([[len(t), 1.0] for t in texts], np.float32)

    first = CachedEmbedder(Counting(), tmp_path)
    first.embed(["a", "bb"])
    second = CachedEmbedder(Counting(), tmp_path)  # a new process would see the file
    out = second.embed(["bb", "ccc", "a"])
    assert Counting.calls == [["a", "bb"], ["ccc"]]
    assert out[:, 0].tolist() == [2, 3, 1]


@pytest.mark.slow
def test_a_view_that_sees_a_toilet_is_closer_to_toilet(objects, vocab, minilm):
    objs = objects[TOILET_VP]
    feats = view_features(objs, vocab.rows, vocab.vectors)
    assert feats.shape == (36, 385)
    toilet = minilm.embed(["toilet"])[0]
    obj = next(o for o in objs if o.name == "toilet")
    seen = [v for v in range(36) if feats[v, -1] > 0]
    cos = {v: feats[v, :-1] @ toilet / np.linalg.norm(feats[v, :-1]) for v in seen}
    with_toilet, without = set(obj.views.tolist()), [cos[v] for v in seen if v not in obj.views]
    biggest = int(obj.views[np.argmax(obj.boxes[:, 2] * obj.boxes[:, 3])])
    # This is a bathroom: every view holds bathroom things, so compare like for like.
    assert cos[biggest] > max(without)
    assert np.mean([cos[v] for v in with_toilet]) > np.mean(without) + 0.1


def test_coverage_and_node_feature_are_the_area_weighted_pool(objects, vocab):
    objs = objects[TOILET_VP]
    feats = view_features(objs, vocab.rows, vocab.vectors)
    areas = [(o, k, o.boxes[k, 2] * o.boxes[k, 3]) for o in objs for k in range(len(o.views))]
    expected = sum(a * vocab.vectors[vocab.rows[o.name]] for o, _, a in areas) / sum(a for _, _, a in areas)
    assert np.allclose(node_feature(feats), expected, atol=1e-5)
    view3 = sum(a for o, k, a in areas if o.views[k] == 3)
    assert feats[3, -1] == pytest.approx(view3 / IMAGE_AREA)


def test_a_viewpoint_with_no_objects_and_an_unknown_name(vocab):
    empty = view_features([], vocab.rows, vocab.vectors)
    assert empty.shape == (36, 385) and not empty.any() and not node_feature(empty).any()
    assert not direction_knowledge([], vocab.rows, vocab.vectors).any()
    odd = AnnotatedObject("9", "flux capacitor", np.array([0]), np.array([[0.0, 0, 10, 10]]))
    with pytest.raises(DataError, match="object 9: name 'flux capacitor' has no embedding"):
        view_features([odd], vocab.rows, vocab.vectors)


def test_knowledge_vectors_sum_the_top_k_boxes():
    vectors = np.eye(4, dtype=np.float32)
    rows = {"a": 0, "b": 1, "c": 2, "d": 3}
    boxes = lambda *wh: np.array([[0, 0, w, h] for w, h in wh], dtype=float)  # noqa: E731
    objs = [AnnotatedObject("1", "a", np.array([0, 1]), boxes((10, 10), (1, 1))),
            AnnotatedObject("2", "b", np.array([0]), boxes((20, 20))),
            AnnotatedObject("3", "c", np.array([0, 1]), boxes((5, 5), (3, 3))),
            AnnotatedObject("4", "d", np.array([1]), boxes((2, 2)))]
    k = direction_knowledge(objs, rows, vectors, top_k=2)
    assert k[0].tolist() == [1, 1, 0, 0]  # b (400) and a (100) beat c (25)
    assert k[1].tolist() == [0, 0, 1, 1]  # c (9) and d (4) beat a (1)
    assert not k[2:].any()
    assert frontier_knowledge([(k, 0), (k, 1)]).tolist() == [1, 1, 1, 1]
    assert visited_knowledge(k, [0]).tolist() == [0, 0, 1, 1]
    with pytest.raises(ValueError):
        frontier_knowledge([])


def test_store_round_trip_memory_mapped_and_resumable(tmp_path):
    rng = np.random.default_rng(0)
    items = [(f"scan_vp{i}", rng.standard_normal((36, 8)).astype(np.float32)) for i in range(6)]
    out = tmp_path / "views.h5"
    values = dict(items)
    # A build that stopped after three viewpoints leaves a partial file and its list of finished keys, not the
    # output; a fourth dataset it was writing holds no data and is not listed, so it is written again.
    with h5py.File(partial_path(out), "w") as f:
        for key, arr in items[:3]:
            f.create_dataset(key, data=arr)
        f.create_dataset(items[3][0], shape=(36, 8), dtype=np.float32)
    done_path(out).write_text(json.dumps([k for k, _ in items[:3]]))
    assert completed_keys(out) == {k for k, _ in items[:3]} and not out.exists()
    assert write_view_features(out, list(values), values.__getitem__) == 3
    assert not partial_path(out).exists() and not done_path(out).exists()
    store = FeatureStore(out)
    assert store._views is not None  # contiguous float32: memory-mapped
    assert len(store) == 6 and store.dim == 8
    for key, arr in items:
        assert np.array_equal(store[key], arr)
    assert np.array_equal(store.get_many(["scan_vp1", "scan_vp4"]), np.stack([items[1][1], items[4][1]]))
    assert np.array_equal(store.get("scan", "vp2"), items[2][1])
    with pytest.raises(KeyError, match="key scan_nope: no features"):
        store["scan_nope"]


def test_store_reads_a_users_compressed_file_and_rejects_bad_ones(tmp_path):
    good = tmp_path / "vit.h5"
    with h5py.File(good, "w") as f:
        f.create_dataset("s_a", data=np.ones((36, 768), np.float32), compression="gzip")
        f.create_dataset("s_b", data=np.full((36, 768), np.nan, np.float32), compression="gzip")
    store = FeatureStore(good)
    assert store._views is None and store["s_a"].shape == (36, 768)
    with pytest.raises(DataError, match="key s_b: .*non-finite"):
        store["s_b"]
    truncated = tmp_path / "truncated.h5"
    truncated.write_bytes((tmp_path / "vit.h5").read_bytes()[:3000])
    with pytest.raises(DataError, match="truncated.h5: not a readable HDF5 file"):
        FeatureStore(truncated)
    wrong = tmp_path / "wrong.h5"
    with h5py.File(wrong, "w") as f:
        f.create_dataset("s_a", data=np.ones((12, 5), np.float32))
    with pytest.raises(DataError, match=r"key s_a: \(12, 5\), expected shape \(36, D\)"):
        FeatureStore(wrong)
    # A store whose second dataset has another shape names the file and the key when it is opened.
    mixed = tmp_path / "mixed.h5"
    with h5py.File(mixed, "w") as f:
        f.create_dataset("s_a", data=np.ones((36, 8), np.float32))
        f.create_dataset("s_b", data=np.ones((36, 9), np.float32))
    with pytest.raises(DataError, match=r"mixed.h5: key s_b: shape \(36, 9\), dtype float32; every viewpoint"):
        FeatureStore(mixed)
    with pytest.raises(DataError, match="file not found"):
        FeatureStore(tmp_path / "none.h5")


def test_resuming_with_other_settings_is_an_error(tmp_path):
    out = tmp_path / "v.h5"
    with h5py.File(partial_path(out), "w") as f:
        f.attrs["embedding"] = "glove"
        f.create_dataset("s_a", data=np.ones((36, 4), np.float32))
    done_path(out).write_text(json.dumps(["s_a"]))
    with pytest.raises(DataError, match="resuming a build with embedding='glove', asked for 'minilm'"):
        write_view_features(out, ["s_a"], lambda k: np.ones((36, 4), np.float32), attrs={"embedding": "minilm"})


def test_bevbert_patch_features_with_depth(tmp_path):
    feats, depth = tmp_path / "patch.h5", tmp_path / "depth.h5"
    with h5py.File(feats, "w") as f, h5py.File(depth, "w") as d:
        f.create_dataset("s_a", data=np.zeros((12, 4 * 6, 16), np.float32))
        d.create_dataset("s_a", data=np.ones((12, 4, 6), np.float32))
        f.create_dataset("s_b", data=np.zeros((12, 25, 16), np.float32))
        d.create_dataset("s_b", data=np.ones((12, 4, 6), np.float32))
    store = PatchFeatureStore(feats, depth)
    patches, dep = store["s_a"]
    assert patches.shape == (12, 24, 16) and dep.shape == (12, 4, 6) and "s_a" in store
    with pytest.raises(DataError, match="key s_b: 25 patches but a 4x6 depth grid"):
        store["s_b"]
    with pytest.raises(KeyError):
        store["s_c"]


def test_real_build_of_one_scan(tmp_path, objects, vocab):
    keys = [k for k in objects if k[0] == "17DRP5sb8fy"]
    out = tmp_path / "scan.h5"
    write_view_features(out, [f"{s}_{v}" for s, v in keys],
                        lambda key: view_features(objects[tuple(key.split("_", 1))], vocab.rows, vocab.vectors))
    store = FeatureStore(out)
    assert len(store) == len(keys) and store.shape == (36, 385)
    assert math.isclose(float(store.get(*TOILET_VP)[3, -1]), float(view_features(objects[TOILET_VP], vocab.rows,
                                                                                  vocab.vectors)[3, -1]))
