import json
import lzma
import shutil

import pytest

from stratxplore.data.check import check_data
from stratxplore.data.connectivity import load_connectivity, parse_connectivity
from stratxplore.data.errors import DataError
from stratxplore.data.objects import load_objects, parse_objects
from stratxplore.data.r2r import load_episodes, load_r2r, parse_paths
from stratxplore.data.source import BUNDLED, DataSource


def test_bundled_counts(source):
    assert len(source.scans()) == 90
    splits = ("train", "heldout", "val_seen", "val_unseen", "test")
    assert [len(load_r2r(source, s)) for s in splits] == [4205, 470, 340, 783, 1391]  # train + heldout: 4675
    eps = load_episodes(source, "val_unseen")
    assert len(eps) == 2349 and eps[0].instr_id == f"{eps[0].path_id}_0" and eps[2].instr_id.endswith("_2")
    conn = load_connectivity(source, "17DRP5sb8fy")
    assert conn.positions.shape == (len(conn.ids), 3) and not conn.navigable.diagonal().any()


def test_objects_skip_entries_seen_nowhere(source):
    objects = load_objects(source)
    assert len(objects) == 10567
    seen = objects["17DRP5sb8fy", "00ebbf3782c64d74aaf7dd39cd561175"]
    toilet = next(o for o in seen if o.object_id == "70")
    assert toilet.name == "toilet" and toilet.views[0] == 3 and toilet.boxes[0].tolist() == [559, 282, 81, 198]
    assert all(len(o.views) > 0 for objs in objects.values() for o in objs)
    assert next(o for o in seen if o.object_id == "69").name == "bath cabinet"  # 'bath#cabinet' in the file


@pytest.mark.slow
def test_data_check_passes_on_the_bundle(source):
    assert check_data(source, progress=False) == []


def _external_copy(tmp_path):
    """A plain-file copy of a few bundled files, in the layout of the reference data."""
    root = tmp_path / "data"
    for rel in ("connectivity/scans.txt", "connectivity/17DRP5sb8fy_connectivity.json", "r2r/R2R_val_seen.json"):
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_bytes(lzma.decompress((BUNDLED / (rel + ".xz")).read_bytes()))
    shutil.copy(BUNDLED / "SHA256SUMS", root / "SHA256SUMS")
    return root


def test_external_root_by_flag_and_environment(tmp_path, monkeypatch):
    root = _external_copy(tmp_path)
    assert DataSource.resolve(root).path("r2r/R2R_val_seen.json") == root / "r2r/R2R_val_seen.json"
    monkeypatch.setenv("STRATXPLORE_DATA_ROOT", str(root))
    src = DataSource.resolve()
    assert not src.bundled and len(load_r2r(src, "val_seen")) == 340
    with pytest.raises(DataError, match="file not found"):
        load_r2r(src, "train")
    with pytest.raises(DataError, match="not a folder"):
        DataSource.resolve(tmp_path / "missing")


def test_data_check_names_the_damaged_file_and_record(tmp_path):
    root = _external_copy(tmp_path)
    conn = root / "connectivity/17DRP5sb8fy_connectivity.json"
    records = json.loads(conn.read_text())
    records[3]["pose"] = records[3]["pose"][:12]
    conn.write_text(json.dumps(records))
    problems = check_data(DataSource.resolve(root), progress=False)
    assert any(str(conn) in p and "does not match SHA256SUMS" in p for p in problems)
    assert any(str(conn) in p and "record 3" in p and "'pose'" in p for p in problems)
    assert any("1LXtFkjw3qL_connectivity.json: file not found" in p for p in problems)


GOOD = {"image_id": "a", "pose": [1.0] * 16, "included": True, "visible": [False, True],
        "unobstructed": [False, True], "height": 1.5}


@pytest.mark.parametrize("change, message", [
    ({"pose": [0.0] * 15}, "'pose' must be 16 finite numbers"),
    ({"pose": [float("nan")] * 16}, "'pose' must be 16 finite numbers"),
    ({"unobstructed": [True]}, "'unobstructed' must be 2 booleans"),
    ({"included": 1}, "'included' must be true or false"),
    ({"image_id": "b"}, "duplicate image_id 'b'"),
    ({"height": None}, "'height' must be a finite number"),
])
def test_connectivity_bad_records(change, message):
    records = [dict(GOOD, image_id="b"), dict(GOOD, **change)]
    with pytest.raises(DataError, match="conn.json: record 1") as err:
        parse_connectivity(records, "s", "conn.json")
    assert message in str(err.value)


def test_connectivity_missing_field_and_bad_file():
    with pytest.raises(DataError, match="record 0 \\(a\\): missing field 'height'"):
        parse_connectivity([{k: v for k, v in GOOD.items() if k != "height"}], "s", "c.json")
    with pytest.raises(DataError, match="non-empty JSON list"):
        parse_connectivity({}, "s", "c.json")


@pytest.mark.parametrize("change, message", [
    ({"path": []}, "'path' must be a non-empty list"),
    ({"heading": "north"}, "'heading' must be a finite number"),
    ({"instructions": [3]}, "'instructions' must be a non-empty list of strings"),
    ({"distance": -1}, "'distance' must be a non-negative number"),
])
def test_r2r_bad_records(change, message):
    rec = {"scan": "s", "path_id": 7, "path": ["a", "b"], "heading": 0.0, "instructions": ["go"], "distance": 1.0}
    with pytest.raises(DataError, match=f"r2r.json: record 1 \\(path_id 7\\): {message}"):
        parse_paths([dict(rec, path_id=6), dict(rec, **change)], "r2r.json")
    with pytest.raises(DataError, match="missing field 'scan'"):
        parse_paths([{k: v for k, v in rec.items() if k != "scan"}], "r2r.json")
    with pytest.raises(DataError, match="duplicate path_id"):
        parse_paths([rec, rec], "r2r.json")


def test_reverie_episodes(source, tmp_path):
    from stratxplore.data.r2r import load_reverie

    eps = load_reverie(source, "val_seen")
    assert len(eps) == 1384 and eps[0].episode.instr_id.endswith("_0") and eps[0].object_id.isdigit()
    root = _external_copy(tmp_path)
    (root / "reverie").mkdir()
    (root / "reverie/REVERIE_val_seen.json").write_text('[{"id": "1_2", "scan": "s"}]')
    with pytest.raises(DataError, match="REVERIE_val_seen.json: record 0: missing field 'objId'"):
        load_reverie(DataSource.resolve(root), "val_seen")


def test_unknown_split_and_scan(source):
    with pytest.raises(DataError, match="unknown R2R split 'dev'"):
        load_r2r(source, "dev")
    with pytest.raises(DataError, match="no connectivity for scan 'nope'"):
        load_connectivity(source, "nope")


def test_malformed_json_names_the_file(tmp_path):
    root = _external_copy(tmp_path)
    (root / "r2r/R2R_val_seen.json").write_text('[{"scan": ')
    with pytest.raises(DataError, match="R2R_val_seen.json: malformed JSON"):
        load_r2r(DataSource.resolve(root), "val_seen")


def test_objects_bad_records():
    good = {"name": "kitchen#cabinet", "visible_pos": [3], "bbox2d": [[1, 2, 3, 4]]}
    parsed = parse_objects({"s_v": {"1": good, "2": dict(good, visible_pos=[], bbox2d=[])}}, "o.json")
    assert [o.name for o in parsed["s", "v"]] == ["kitchen cabinet"]
    with pytest.raises(DataError, match="key 's_v', object 1: 'visible_pos' must be a list of view indices"):
        parse_objects({"s_v": {"1": dict(good, visible_pos=[36])}}, "o.json")
    with pytest.raises(DataError, match="one box per visible view"):
        parse_objects({"s_v": {"1": dict(good, bbox2d=[])}}, "o.json")
    with pytest.raises(DataError, match="key 'sv': expected '<scan>_<viewpoint>'"):
        parse_objects({"sv": {}}, "o.json")
