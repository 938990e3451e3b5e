"""`clothcli sim dataset`: garments in separate processes, one catalog, resumable."""

from collect_rigs import sim_rig_file

from clothcli.cli.app import run
from clothcli.collect.dataset import iterations_per_garment, session_seed
from clothcli.store.catalog import Catalog


def test_full_preset_spreads_the_papers_6616_iterations_over_153_garments():
    counts = iterations_per_garment(153, 43, 6616)
    assert sum(counts) == 6616 and set(counts) == {43, 44} and len(counts) == 153
    assert session_seed(0, 1) != session_seed(0, 2) and session_seed(0, 1) == session_seed(0, 1)


def test_dataset_on_two_processes_then_rerun_completes_what_is_missing(tmp_path, capsys):
    rig = sim_rig_file(tmp_path, tactile_size=(96, 72))
    base = ["--data", str(tmp_path / "d"), "sim", "dataset", "--rig", str(rig), "--garments", "3", "--seed", "5",
            "--jobs", "2"]
    assert run([*base, "--iterations", "1"]) == 0
    with Catalog.open(tmp_path / "d") as catalog:
        first = {s["garment_id"]: s["session_id"] for s in catalog.sessions()}
        assert sorted(first) == [1, 2, 3]
        assert {g["garment_id"]: g["sim_seed"] for g in catalog.garments()} == {1: 5, 2: 5, 3: 5}
        assert all(catalog.label_kinds(g) == {"sim_truth"} for g in first)
    # asking for more iterations continues the same sessions; asking again finds nothing to do
    assert run([*base, "--iterations", "2"]) == 0
    capsys.readouterr()
    assert run([*base, "--iterations", "2"]) == 0
    assert "6" in capsys.readouterr().out
    with Catalog.open(tmp_path / "d") as catalog:
        assert {s["garment_id"]: s["session_id"] for s in catalog.sessions()} == first
        assert all(s["status"] == "finished" for s in catalog.sessions())
        rows = catalog.iterations()
        assert sorted((r.garment_id, r.iteration_index) for r in rows) == [(g, i) for g in (1, 2, 3) for i in (0, 1)]
        assert {r.sensor_id for r in rows if r.garment_id == 1} == {catalog.session(first[1])["sensor_id"]}
    assert run(["--data", str(tmp_path / "d"), "data", "check"]) == 0


def test_dataset_bad_input_is_one_line(tmp_path, capsys):
    for argv, message in ((["--preset", "huge"], "unknown preset"), (["--preset", "small", "--jobs", "0"], "--jobs"),
                          (["--preset", "small", "--tactile-size", "big"], "--tactile-size"),
                          (["--preset", "small", "--garments", "0"], "at least 1")):
        assert run(["--data", str(tmp_path), "sim", "dataset", *argv]) != 0
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1
