"""The decoded training cache and the data path around it: the same inputs as the recordings give, no
max-contact scan of recordings that carry their contact measure, rebuilt only for what changed,
unreadable recordings skipped by name (or refused with --strict), repeatable CPU training, threads."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from learn_store import make_learn_store

from clothcli.cli.app import run
from clothcli.errors import ClothError
from clothcli.learn import cache as cache_mod
from clothcli.learn.cache import CacheSpec, FrameCache
from clothcli.learn.datasets import CachedTactileDataset, collect_samples, make_dataset, prepare_samples
from clothcli.learn.threads import thread_count
from clothcli.learn.train import TrainConfig, train
from clothcli.schema import load_schema
from clothcli.store.catalog import Catalog


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    return make_learn_store(tmp_path_factory.mktemp("cache") / "data", n_garments=4, iterations=4, n_frames=30)


def _samples(root, network="tactile"):
    with Catalog.open(root, create=False) as catalog:
        return collect_samples(catalog, load_schema(), network)


def _corrupt(path) -> None:
    """Overwrite a middle frame's chunk: the file opens, the frame fails its checksum. (A chunk zeroed whole,
    checksum included, would pass Fletcher-32: schemas/recording.md says so.)"""
    with h5py.File(path, "r") as h5:
        frames = h5["gelsight/frames"]
        info = frames.id.get_chunk_info(frames.shape[0] // 2)
    data = bytearray(path.read_bytes())
    data[info.byte_offset: info.byte_offset + info.size] = b"\x07" * info.size
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("network", ["tactile", "video", "depth"])
@pytest.mark.parametrize("training", [False, True])
def test_cache_gives_exactly_the_inputs_the_recordings_give(store, network, training):
    samples = _samples(store, network)[:10]
    hw = (24, 30)
    sets = []
    for use_cache in (True, False):
        prepared = prepare_samples(store, network, samples, hw, use_cache)
        ds = make_dataset(network, store, prepared.samples, prepared.cache, hw, training, seed=3)
        ds.set_epoch(2)
        sets.append(ds)
    cached, direct = sets
    for i in range(len(samples)):
        (xa, ta), (xb, tb) = cached[i], direct[i]
        assert xa.dtype == xb.dtype == torch.float32 and torch.equal(ta, tb)
        assert torch.equal(xa, xb), (network, i)
    if isinstance(cached, CachedTactileDataset):  # a whole batch in one gather: the same items
        xs, ts = cached.__getitems__([3, 0, 7])
        assert torch.equal(xs[1], cached[0][0]) and torch.equal(ts[2], cached[7][1])


def test_recordings_with_a_stored_contact_measure_are_never_scanned(tmp_path):
    new = make_learn_store(tmp_path / "new", n_garments=2, iterations=3)
    old = make_learn_store(tmp_path / "old", n_garments=2, iterations=3, store_contact=False, format_version=1)
    new_samples, old_samples = _samples(new), _samples(old)
    assert prepare_samples(new, "tactile", new_samples, (16, 20), True).scanned == 0
    first = prepare_samples(old, "tactile", old_samples, (16, 20), True)
    assert first.scanned == len(old_samples) > 0  # format-1 files: judged once, into the cache
    again = prepare_samples(old, "tactile", old_samples, (16, 20), True)
    assert again.scanned == 0 and again.added == 0
    # both give the same max-contact frames (the stored measure is the verdict's own)
    a = FrameCache.for_dataset(new, CacheSpec("image", (16, 20)))
    b = FrameCache.for_dataset(old, CacheSpec("image", (16, 20)))
    index_of = [[e.max_contact for _, e in sorted(c.entries.items())] for c in (a, b)]
    assert index_of[0] == index_of[1]


def test_a_newer_contact_verdict_rejudges_once(tmp_path, monkeypatch):
    root = make_learn_store(tmp_path / "d", n_garments=2, iterations=2)
    samples = _samples(root)
    assert prepare_samples(root, "tactile", samples, (16, 20), True).scanned == 0
    monkeypatch.setattr(cache_mod, "VERDICT_VERSION", cache_mod.VERDICT_VERSION + 1)
    assert prepare_samples(root, "tactile", samples, (16, 20), True).scanned == len(samples)
    assert prepare_samples(root, "tactile", samples, (16, 20), True).scanned == 0


def test_only_new_or_changed_recordings_are_decoded_again(tmp_path):
    root = make_learn_store(tmp_path / "d", n_garments=2, iterations=3)
    samples = _samples(root)
    assert prepare_samples(root, "video", samples, (16, 20), True).added == len(samples)
    assert prepare_samples(root, "video", samples, (16, 20), True).added == 0
    changed = root / samples[1].path
    data = changed.read_bytes()
    changed.unlink()
    changed.write_bytes(data + b"\0")  # a different file under the same name
    assert prepare_samples(root, "video", samples, (16, 20), True).added == 1
    other_size = prepare_samples(root, "video", samples, (24, 30), True)
    assert other_size.added == len(samples)  # another preprocessing: its own cache folder
    caches = sorted(p.name for p in (root / "cache").iterdir())
    assert len(caches) == 2 and all(name.startswith("video-") for name in caches)


def test_an_interrupted_build_keeps_what_it_finished(tmp_path, monkeypatch):
    root = make_learn_store(tmp_path / "d", n_garments=2, iterations=3)
    samples = _samples(root)
    monkeypatch.setattr(cache_mod, "_SAVE_EVERY", 2)
    calls = {"n": 0}
    real = cache_mod.prepare

    def dies_after_three(*args):
        calls["n"] += 1
        if calls["n"] > 3:
            raise KeyboardInterrupt
        return real(*args)

    monkeypatch.setattr(cache_mod, "prepare", dies_after_three)
    with pytest.raises(KeyboardInterrupt):
        prepare_samples(root, "tactile", samples, (16, 20), True)
    monkeypatch.setattr(cache_mod, "prepare", real)
    resumed = prepare_samples(root, "tactile", samples, (16, 20), True)
    assert resumed.added == len(samples) - 2  # the two saved before the interruption are kept
    prepared = prepare_samples(root, "tactile", samples, (16, 20), False)
    direct = make_dataset("tactile", root, samples, prepared.cache, (16, 20), False, 0)
    cached = make_dataset("tactile", root, samples, resumed.cache, (16, 20), False, 0)
    for i in range(len(samples)):
        assert torch.equal(cached[i][0], direct[i][0])


def _config(network: str, **kw) -> TrainConfig:
    return TrainConfig(network, **{"epochs": 1, "batch": 8, "workers": 0, "device": "cpu", "seed": 1, **kw})


@pytest.fixture
def corrupt_store(tmp_path):
    root = make_learn_store(tmp_path / "d", n_garments=4, iterations=3, n_frames=30)
    bad = _samples(root)[2].path
    _corrupt(root / bad)
    return root, bad


@pytest.mark.parametrize("use_cache", [True, False])
def test_training_skips_an_unreadable_recording_by_name(corrupt_store, tmp_path, use_cache):
    root, bad = corrupt_store
    result = train(root, tmp_path / "m", _config("video", cache=use_cache, workers=2))
    assert [p for p, _ in result.unreadable] == [bad]
    assert "damaged recording" in result.unreadable[0][1]
    assert sum(result.counts.values()) == len(_samples(root)) - 1
    with pytest.raises(ClothError, match=rf"1 unreadable recording\(s\) \(--strict\): {bad}"):
        train(root, tmp_path / "strict", _config("video", cache=use_cache, strict=True))


def test_train_and_eval_cli_warn_and_count_never_a_worker_traceback(corrupt_store, tmp_path, capsys):
    root, bad = corrupt_store
    model = tmp_path / "m"
    assert run(["--data", str(root), "train", "video", "--epochs", "1", "--out", str(model), "--workers", "2",
                "--device", "cpu", "--batch", "8"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "skipping 1 unreadable recording(s)" in out and bad in out and "Traceback" not in out
    assert run(["--data", str(root), "eval", str(model), "--workers", "2", "--no-cache"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "Traceback" not in out and "1 unreadable skipped" in out and bad in out
    assert run(["--data", str(root), "train", "video", "--epochs", "1", "--out", str(tmp_path / "s"),
                "--strict", "--device", "cpu"]) == 1
    err = capsys.readouterr().err
    assert "unreadable" in err and bad in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def _metrics(path):
    with open(path) as fh:
        return [{k: v for k, v in row.items() if k != "seconds"} for row in csv.DictReader(fh)]


def test_two_cli_runs_with_the_same_seed_give_identical_metrics(store, tmp_path):
    """Issue 18, item 10: `train tactile --epochs 3 --seed 0` twice on the same store → identical metrics."""
    outs = [tmp_path / "a", tmp_path / "b"]
    for out in outs:
        assert run(["--data", str(store), "train", "tactile", "--epochs", "3", "--seed", "0", "--out", str(out),
                    "--device", "cpu", "--batch", "8"]) == 0
    a, b = _metrics(outs[0] / "metrics.csv"), _metrics(outs[1] / "metrics.csv")
    assert len(a) == 3 and a == b


def test_the_same_data_committed_in_another_order_trains_the_same(tmp_path):
    """A dataset collected by parallel processes has its catalog rows in whichever order they committed."""
    kw = {"n_garments": 4, "iterations": 3}
    first = make_learn_store(tmp_path / "first", **kw)
    second = make_learn_store(tmp_path / "second", order=[3, 1, 0, 2], **kw)
    ra = train(first, tmp_path / "a", _config("tactile", epochs=2))
    rb = train(second, tmp_path / "b", _config("tactile", epochs=2))
    strip = [{k: v for k, v in row.items() if k != "seconds"} for row in ra.history]
    assert strip == [{k: v for k, v in row.items() if k != "seconds"} for row in rb.history]


def test_bf16_autocast_trains_on_cpu_too(store, tmp_path):
    result = train(store, tmp_path / "amp", _config("tactile", amp=True))
    assert np.isfinite(result.history[-1]["train_loss"])


def test_thread_policy(monkeypatch):
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    monkeypatch.delenv("LOCAL_WORLD_SIZE", raising=False)
    monkeypatch.setattr("clothcli.learn.threads.usable_cores", lambda: 8)
    assert thread_count(workers=2) == 6 and thread_count(workers=12) == 1 and thread_count(2, threads=3) == 3
    monkeypatch.setenv("LOCAL_WORLD_SIZE", "2")
    assert thread_count(workers=1) == 3
    monkeypatch.setenv("OMP_NUM_THREADS", "5")
    assert thread_count(workers=2) == 5 and thread_count(2, threads=1) == 1
    with pytest.raises(ClothError, match="--threads"):
        thread_count(0, threads=0)
    monkeypatch.setenv("OMP_NUM_THREADS", "many")
    with pytest.raises(ClothError, match="OMP_NUM_THREADS"):
        thread_count(0)


def test_training_uses_the_thread_count_it_was_given_and_restores_it(store, tmp_path):
    before = torch.get_num_threads()
    result = train(store, tmp_path / "t", _config("depth", threads=1))
    assert result.threads == 1 and torch.get_num_threads() == before
    from clothcli.learn.checkpoint import load_checkpoint

    assert load_checkpoint(result.checkpoint)["config"]["threads"] == 1


def test_data_cache_builds_and_checks(tmp_path, capsys):
    root = make_learn_store(tmp_path / "d", n_garments=2, iterations=3)
    assert run(["--data", str(root), "data", "cache", "--check"]) == 1
    assert run(["--data", str(root), "data", "cache", "--network", "all"]) == 0
    out = capsys.readouterr().out
    assert "image-64x80" in out and "video-64x80" in out and "depth-64x64" in out
    assert run(["--data", str(root), "data", "cache", "--check", "--network", "all"]) == 0
    assert run(["--data", str(root), "data", "cache", "--network", "smell"]) == 1


def test_the_cli_starts_without_torch_h5py_or_opencv(tmp_path):
    """`clothcli --help` and `data info` must not pay for the heavy imports (issue 14, item 6)."""
    root = make_learn_store(tmp_path / "d", n_garments=1, iterations=1)
    code = ("import sys; from clothcli.cli.app import run; heavy = ('torch', 'h5py', 'cv2', 'numpy'); "
            "print(sorted(m for m in heavy if m in sys.modules)); "
            f"run(['--data', {str(root)!r}, 'data', 'info']); "
            "print(sorted(m for m in heavy if m in sys.modules))")
    lines = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.splitlines()
    assert lines[0] == "[]" and lines[-1] == "[]"


@pytest.fixture(scope="module")
def dotted(tmp_path_factory):
    """Frames of 128 x 96 with printed dots: enough pixels for a dot to be told from the cloth."""
    return make_learn_store(tmp_path_factory.mktemp("dots") / "data", n_garments=2, iterations=2, n_frames=12,
                            height=96, width=128, dots=True)


@pytest.mark.parametrize("markers", ["keep", "remove"])
@pytest.mark.parametrize("use_cache", [True, False])
def test_cached_input_is_the_preprocessing_inference_uses(dotted, markers, use_cache):
    """The cache's rows are the frames resized once (their dots removed first, with "remove"); the input equals
    `tactile_input` of the raw frames, from the cache or straight from the recordings."""
    from clothcli.learn.preprocess import tactile_input
    from clothcli.perception.markers import marker_mask
    from clothcli.store.recording import open_iteration

    store = dotted
    samples = _samples(store)[:4]
    prepared = prepare_samples(store, "tactile", samples, (24, 30), use_cache, markers=markers)
    assert prepared.cache.spec.markers == markers
    ds = make_dataset("tactile", store, samples, prepared.cache, (24, 30), False, 0)
    for i, s in enumerate(samples):
        with open_iteration(store / s.path) as h5:
            m = prepared.cache.entries[s.path].max_contact
            frame, background = h5["gelsight/frames"][m], h5["gelsight/background"][()]
            want = tactile_input(frame, background, (24, 30), markers)
        assert marker_mask(background).mean() > 0.02  # (the dots are there to remove)
        assert np.array_equal(ds[i][0].numpy(), want)
        assert not np.array_equal(want, tactile_input(frame, background, (24, 30),
                                                      "keep" if markers == "remove" else "remove"))


def test_caches_of_frames_as_recorded_keep_their_keys():
    """A cache built before the markers could be removed is still found (the keys of DATA/cache/ folders of
    that time), and one with the dots removed is another folder; the depth network has no markers."""
    assert CacheSpec("image", (64, 80)).key == "3709d622e946"
    assert CacheSpec("video", (64, 80)).key == "d7931ee6e821"
    assert CacheSpec.for_network("depth", (64, 80), markers="remove").key == "7ce8c74275fd"
    assert CacheSpec("image", (64, 80), markers="remove").key != CacheSpec("image", (64, 80)).key
    with pytest.raises(ClothError, match="--markers 'blur'"):
        CacheSpec("image", (64, 80), markers="blur")


def test_infer_reads_the_stored_max_contact_frame_and_predicts_the_same(store):
    from clothcli.learn.infer import LoadedModel, predict_frames, predict_iteration
    from clothcli.learn.models import arch_spec, build_model
    from clothcli.store.recording import read_iteration

    heads = {p.key: p.n_classes for p in load_schema().properties}
    for network in ("tactile", "video"):
        torch.manual_seed(0)
        model = LoadedModel(build_model(network, "compact", heads).eval(), network, "compact",
                            arch_spec("compact").input_hw, list(heads), load_schema(), "m")
        path = store / _samples(store)[0].path
        rec = read_iteration(path)
        fast, full = predict_iteration(model, path), predict_frames(model, rec.frames_rgb, rec.background_rgb)
        assert fast.max_contact_index == full.max_contact_index == rec.max_contact_index
        for a, b in zip(fast.properties, full.properties, strict=True):
            assert a.probabilities == pytest.approx(b.probabilities, abs=1e-6)


def test_data_check_says_each_files_format_version(tmp_path, capsys):
    root = make_learn_store(tmp_path / "d", n_garments=2, iterations=2)
    make_learn_store(tmp_path / "d", n_garments=3, iterations=1, format_version=1, order=[2])
    assert run(["--data", str(root), "data", "check"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "recording format: version 2: 4 file(s), version 1: 1 file(s)" in out
    assert "old_format" in out and "g0002" in out


def test_the_cuda_step_runs_on_cpu_channels_last_and_bf16():
    """The training step CUDA runs (channels-last model and input, bf16 autocast), exercised on the CPU."""
    from clothcli.learn.models import build_model
    from clothcli.learn.train import _Step

    heads = {p.key: p.n_classes for p in load_schema().properties}
    model = build_model("tactile", "compact", heads).to(memory_format=torch.channels_last).train()
    opt = torch.optim.SGD(model.parameters(), lr=0.01)
    step = _Step(model, opt, list(heads), torch.device("cpu"), 10.0, amp=True, channels_last=True)
    assert step.inputs(torch.zeros(2, 3, 64, 80)).is_contiguous(memory_format=torch.channels_last)
    before = [p.detach().clone() for p in model.parameters()]
    loss, _, _ = step(torch.randn(4, 3, 64, 80), torch.zeros(4, len(heads), dtype=torch.long))
    assert torch.isfinite(loss) and any(not torch.equal(a, b) for a, b in zip(before, model.parameters(), strict=True))


def test_a_recording_damaged_after_the_check_is_one_line_from_a_worker(tmp_path):
    """--no-cache reads every epoch: a file that breaks mid-run ends in one line naming it, not a traceback."""
    root = make_learn_store(tmp_path / "d", n_garments=2, iterations=2, n_frames=30)
    samples = _samples(root)
    prepared = prepare_samples(root, "tactile", samples, (16, 20), False)
    (root / samples[1].path).write_bytes(b"not any more")
    from clothcli.errors import RecordingError
    from clothcli.learn.datasets import make_loader

    loader = make_loader(make_dataset("tactile", root, samples, prepared.cache, (16, 20), False, 0), 1, workers=1)
    with pytest.raises(RecordingError) as info:
        list(loader)
    assert str(info.value).startswith(f"{root / samples[1].path}: not a readable HDF5 file")
    assert "Traceback" not in str(info.value) and "\n" not in str(info.value)


def test_a_collected_dataset_needs_no_max_contact_scan(tmp_path):
    """Issue 14: what `collect` writes carries the measure; building the cache judges nothing."""
    from clothcli.perception.contact import VERDICT_VERSION

    root = tmp_path / "d"
    assert run(["--data", str(root), "collect", "--garment", "1", "--iterations", "2", "--seed", "3"]) == 0
    with Catalog.open(root, create=False) as catalog:
        paths = [r.path for r in catalog.iterations() if r.n_frames > 0]
    assert paths
    cache = FrameCache.for_dataset(root, CacheSpec("video", (16, 20)))
    report = cache.build(root, paths)
    assert report.scanned == 0 and report.added == len(paths) and not report.unreadable
    from clothcli.store.recording import read_iteration

    assert all(read_iteration(root / p).verdict_version == VERDICT_VERSION for p in paths)


def test_loader_workers_fork_safely_after_the_parent_used_opencv():
    """OpenCV's idle pool in the parent used to hang a forked worker's `worker_init` (a real subprocess,
    so that a hang is a timeout here and not a stuck suite)."""
    code = f"""
import sys, time
sys.path.insert(0, {str(Path(__file__).parent)!r})
import cv2, numpy as np
from clothcli.learn.datasets import make_loader
img = np.random.default_rng(0).integers(0, 255, (960, 1280, 3), dtype=np.uint8)
for _ in range(20):
    cv2.GaussianBlur(img, (0, 0), 3.0)
time.sleep(1.5)  # the pool's threads now sleep on their condition variable
for _ in range(3):
    assert sum(len(b) for b in make_loader(list(range(8)), 4, workers=2)) == 8
print("ok")
"""
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)  # its own process group: a hung worker is ended with it
    try:
        out, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail("a loader worker hung in worker_init")
    assert out.strip() == "ok", err
