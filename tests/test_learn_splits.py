"""The paper's split: unseen test garments stratified by textile type, 85/15 within the pool."""

from __future__ import annotations

import json

import pytest

from clothcli.errors import ClothError
from clothcli.learn.splits import PAPER_TEST_FRACTION, load_split_file, make_split


def _paper_sized(n_garments: int = 153, types: int = 20, per_garment: int = 10):
    strata = {g: f"type{g % types}" if g < 140 else "rare" for g in range(n_garments)}
    iterations = [(g, f"recordings/g{g:04d}/s/iter_{i:04d}.h5", i % 5 != 0)
                  for g in range(n_garments) for i in range(per_garment)]
    return strata, iterations


def test_test_garments_are_30_of_153_and_cover_every_type():
    strata, iterations = _paper_sized()
    split = make_split(strata, iterations, seed=3)
    assert len(split.test_garments) == round(153 * PAPER_TEST_FRACTION) == 30
    assert len(split.pool_garments) == 123
    assert {strata[g] for g in split.test_garments} == set(strata.values())  # every type has unseen garments
    for t in set(strata.values()):  # and every type stays in the training pool too
        assert any(strata[g] == t for g in split.pool_garments)


def test_pool_iterations_go_85_15_with_both_success_flags():
    strata, iterations = _paper_sized()
    split = make_split(strata, iterations, seed=3)
    pool = set(split.pool_garments)
    val, train = set(split.val_paths), set(split.train_paths)
    assert not val & train
    pool_items = [(g, p, ok) for g, p, ok in iterations if g in pool]
    assert val | train == {p for _, p, _ in pool_items}
    for flag in (True, False):
        n = sum(1 for _, _, ok in pool_items if ok == flag)
        n_val = sum(1 for _, p, ok in pool_items if ok == flag and p in val)
        assert n_val == round(0.15 * n)
    test_paths = {p for g, p, _ in iterations if g in set(split.test_garments)}
    assert not test_paths & (val | train)
    assert all(split.role(g, p) == "test" for g, p, _ in iterations if p in test_paths)


def test_split_is_seeded():
    strata, iterations = _paper_sized()
    a, b = make_split(strata, iterations, seed=1), make_split(strata, iterations, seed=1)
    c = make_split(strata, iterations, seed=2)
    assert a.to_dict() == b.to_dict()
    assert a.test_garments != c.test_garments


def test_icra18_split_uses_the_catalog_column():
    strata, iterations = _paper_sized(n_garments=10, types=3)
    splits = {g: ("test" if g in (2, 7) else "train") for g in range(10)}
    split = make_split(strata, iterations, seed=0, method="icra18", garment_splits=splits)
    assert split.test_garments == [2, 7]
    splits[4] = None
    with pytest.raises(ClothError, match="no train/test split"):
        make_split(strata, iterations, seed=0, method="icra18", garment_splits=splits)
    with pytest.raises(ClothError, match="unknown split"):
        make_split(strata, iterations, seed=0, method="alphabetical")


def test_split_file_round_trip_and_errors(tmp_path):
    strata, iterations = _paper_sized(n_garments=12, types=3)
    split = make_split(strata, iterations, seed=5)
    path = tmp_path / "split.json"
    split.save(path)
    again = load_split_file(path)
    assert again.method == "file"
    assert (again.test_garments, again.val_paths) == (split.test_garments, split.val_paths)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ClothError, match="not a split file"):
        load_split_file(bad)
    bad.write_text(json.dumps({"method": "x", "seed": 0}))
    with pytest.raises(ClothError, match="missing or malformed"):
        load_split_file(bad)
    doc = split.to_dict()
    doc["test_garments"].append(doc["pool_garments"][0])
    bad.write_text(json.dumps(doc))
    with pytest.raises(ClothError, match="both in the pool and in the test set"):
        load_split_file(bad)
    with pytest.raises(ClothError, match="no such split file"):
        load_split_file(tmp_path / "nope.json")
