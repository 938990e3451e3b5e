"""bench/label_ceiling.py: the labels' predictability from the simulator's hidden physics, on the model's split."""

from __future__ import annotations

import pytest
from bench_scripts import load_bench
from learn_store import make_learn_store

from clothcli.learn.checkpoint import save_checkpoint
from clothcli.learn.splits import Split
from clothcli.sim.garments import generate_garment


@pytest.fixture(scope="module")
def ceiling():
    return load_bench("label_ceiling")  # it imports the audit's regression, as run from bench/


def test_the_ceiling_reads_the_hidden_physics_of_the_unseen_garments(ceiling, tmp_path, capsys):
    root = make_learn_store(tmp_path / "data", n_garments=40, iterations=2, n_frames=4, failed_every=100)
    textiles = {g: generate_garment(g, g).textile for g in range(40)}  # (the store's garment g has sim seed g)
    pool = list(range(30))
    test = [g for g in range(30, 40) if textiles[g] in {textiles[p] for p in pool}]  # textiles the pool has
    assert len(test) >= 3
    split = Split("file", 0, pool, test, [])
    save_checkpoint(root / "models" / "tactile" / "model.pt", {"network": "tactile", "split": split.to_dict()})
    result = ceiling.ceiling(root, root / "models" / "tactile" / "model.pt")
    assert result["n_pool_garments"] == 30 and result["n_unseen_garments"] == len(test)
    both, physics = result["unseen"]["physics + textile"], result["unseen"]["physics"]
    assert both["textile_type"] == 1.0  # told the textile, it names it
    assert all(0.0 <= v <= 1.0 for v in physics.values()) and set(physics) == set(both)
    assert ceiling.main([str(root), "--json", str(tmp_path / "c.json")]) == 0
    assert "Washing method" in capsys.readouterr().out and (tmp_path / "c.json").exists()


def test_a_store_without_simulated_garments_is_refused_in_one_line(ceiling, tmp_path):
    root = make_learn_store(tmp_path / "data", n_garments=3, iterations=2, n_frames=4)
    from clothcli.store.catalog import Catalog
    with Catalog.open(root) as catalog:
        catalog.ensure_garment(99, source="real", name="a shirt")
    split = Split("file", 0, [0, 1, 99], [2], [])
    save_checkpoint(root / "models" / "tactile" / "model.pt", {"network": "tactile", "split": split.to_dict()})
    with pytest.raises(SystemExit, match="not a simulated store"):
        ceiling.main([str(root)])
