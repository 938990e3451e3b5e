"""The fast data paths. Inference on one recording: the predictions are exactly those of the straightforward
computation (every frame read, the contact verdict re-run, each of the 9 frames preprocessed, torch's own
max-pool), while a recording that carries the current verdict's per-frame measure is never re-judged and
only the frames the network uses are read. The direct loader (no cache): the same inputs as the cache,
format-2 images read at the offsets the probe pass found (no HDF5 open), a file changed since read checked."""

from __future__ import annotations

import copy

import h5py
import numpy as np
import pytest
import torch
import torch.nn.functional as F
from learn_store import make_learn_store

from clothcli.learn import infer
from clothcli.learn.infer import LoadedModel, predict_iteration
from clothcli.learn.models import MaxPool2x2, arch_spec, build_model
from clothcli.learn.preprocess import tactile_input, tactile_sequence
from clothcli.perception.contact import judge_contact
from clothcli.perception.frames import sequence_indices
from clothcli.schema import load_schema
from clothcli.store.catalog import Catalog

HEADS = {p.key: p.n_classes for p in load_schema().properties}


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    return make_learn_store(tmp_path_factory.mktemp("infer") / "data", n_garments=2, iterations=3, n_frames=24,
                            height=96, width=128, dots=True)


def _paths(root):
    with Catalog.open(root, create=False) as catalog:
        return [catalog.iteration_path(row) for row in catalog.iterations()]


def _model(network: str, markers: str = "keep") -> LoadedModel:
    torch.manual_seed(3)
    net = build_model(network, "compact", HEADS).eval()
    for m in net.modules():  # BN statistics that are not the identity, so every layer matters
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.uniform_(-0.3, 0.3)
            m.running_var.uniform_(0.5, 2.0)
    return LoadedModel(net, network, "compact", arch_spec("compact").input_hw, list(HEADS), load_schema(), "m",
                       {k: 1.3 for k in HEADS}, markers=markers)


def _reference(model: LoadedModel, path) -> tuple[int, dict[str, np.ndarray]]:
    """The computation before the fast path: all frames read, the verdict re-run, torch's max_pool2d."""
    with h5py.File(path, "r") as h5:
        frames, background = h5["gelsight/frames"][()], h5["gelsight/background"][()]
    index = max(judge_contact(frames, background).max_contact_index, 0)
    plain = copy.deepcopy(model.model)
    for name, module in list(plain.features.named_children()):
        if isinstance(module, MaxPool2x2):
            plain.features._modules[name] = torch.nn.MaxPool2d(kernel_size=2, stride=2)
    if model.network == "video":
        x = tactile_sequence(frames[sequence_indices(index, len(frames))], background, model.input_hw,
                             model.markers)[None]
    else:
        x = tactile_input(frames[index], background, model.input_hw, model.markers)[None]
    with torch.no_grad():
        out = plain(torch.from_numpy(x))
    return index, {k: torch.softmax(v / 1.3, 1)[0].numpy() for k, v in out.items()}


def _set_max_contact(path, index: int) -> None:
    """Move the stored max-contact frame (as a recording whose peak is at `index`)."""
    with h5py.File(path, "r+") as h5:
        h5["verdict"].attrs["max_contact_index"] = index


@pytest.mark.parametrize("markers", ["keep", "remove"])
@pytest.mark.parametrize("network", ["tactile", "video"])
def test_predictions_are_exactly_the_straightforward_computations(store, network, markers, tmp_path):
    model = _model(network, markers)
    for path in _paths(store)[:3]:
        index, want = _reference(model, path)
        got = predict_iteration(model, path)
        assert got.max_contact_index == index
        for p in got.properties:
            assert p.probabilities == [float(v) for v in want[p.key].astype(np.float64)], p.key


def test_an_early_peak_with_repeated_frames_predicts_exactly_the_same(store, tmp_path):
    """Max contact at frame 3: the video's 9 frames repeat frame 0 and 1 (each read and resized once)."""
    path = tmp_path / "early.h5"
    path.write_bytes(_paths(store)[0].read_bytes())
    _set_max_contact(path, 3)
    model = _model("video")
    with h5py.File(path, "r") as h5:
        frames, background = h5["gelsight/frames"][()], h5["gelsight/background"][()]
    x = tactile_sequence(frames[sequence_indices(3, len(frames))], background, model.input_hw)[None]
    assert len(np.unique(sequence_indices(3, len(frames)))) < 9
    with torch.no_grad():
        want = {k: torch.softmax(v / 1.3, 1)[0] for k, v in model.model(torch.from_numpy(x)).items()}
    got = predict_iteration(model, path)
    assert got.max_contact_index == 3
    for p in got.properties:
        assert p.probabilities == [float(v) for v in want[p.key].numpy().astype(np.float64)]


def _spoil_unused_frames(path, used: set[int]) -> None:
    """Overwrite the chunk of every frame the network does not use: reading one fails its checksum."""
    with h5py.File(path, "r") as h5:
        frames = h5["gelsight/frames"]
        infos = [frames.id.get_chunk_info(i) for i in range(frames.shape[0]) if i not in used]
    data = bytearray(path.read_bytes())
    for info in infos:
        data[info.byte_offset: info.byte_offset + info.size] = b"\x07" * info.size
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("network", ["tactile", "video"])
def test_a_current_recording_is_not_rejudged_and_only_its_used_frames_are_read(store, tmp_path, monkeypatch,
                                                                            network):
    src = _paths(store)[1]
    model = _model(network)
    _, want = _reference(model, src)
    with h5py.File(src, "r") as h5:
        index, n = int(h5["verdict"].attrs["max_contact_index"]), h5["gelsight/frames"].shape[0]
    used = set(sequence_indices(index, n).tolist()) if network == "video" else {index}
    path = tmp_path / "spoiled.h5"
    path.write_bytes(src.read_bytes())
    _spoil_unused_frames(path, used)

    def no_scan(*a, **k):
        raise AssertionError("the contact verdict was re-run on a recording that carries it")

    monkeypatch.setattr(infer, "judge_contact", no_scan)
    got = predict_iteration(model, path)
    assert got.max_contact_index == index
    for p in got.properties:
        assert p.probabilities == [float(v) for v in want[p.key].astype(np.float64)]


def test_an_older_verdict_is_judged_again(store, tmp_path, monkeypatch):
    path = tmp_path / "old.h5"
    path.write_bytes(_paths(store)[2].read_bytes())
    with h5py.File(path, "r+") as h5:
        h5["verdict"].attrs["verdict_version"] = 0
    calls = []
    monkeypatch.setattr(infer, "judge_contact", lambda f, b: calls.append(len(f)) or judge_contact(f, b))
    predict_iteration(_model("tactile"), path)
    assert calls == [24]


@pytest.mark.parametrize("shape", [(2, 3, 8, 10), (1, 4, 7, 9), (3, 2, 3, 5), (2, 5, 6, 6)])
def test_the_pool_is_exactly_torchs_max_pool(shape):
    """The same values as F.max_pool2d(2, 2) (floor mode: an odd last row/column is dropped), NaN kept,
    ties, any memory layout; with gradients it is torch's own pool (training is untouched)."""
    g = torch.Generator().manual_seed(sum(shape))
    x = torch.relu(torch.randn(shape, generator=g).round(decimals=1))  # zeros and ties
    x.view(-1)[::7] = float("nan")
    pool = MaxPool2x2()
    with torch.no_grad():
        for inp in (x, x.contiguous(memory_format=torch.channels_last)):
            got, want = pool(inp), F.max_pool2d(inp, 2, 2)
            assert got.shape == want.shape
            assert torch.equal(torch.nan_to_num(got, -1.0), torch.nan_to_num(want, -1.0))
            assert torch.equal(got.isnan(), want.isnan())
    xg = x.nan_to_num(0.0).requires_grad_(True)
    pool(xg).sum().backward()
    xr = x.nan_to_num(0.0).requires_grad_(True)
    F.max_pool2d(xr, 2, 2).sum().backward()
    assert torch.equal(xg.grad, xr.grad)


# ---- the direct loader (--no-cache): the index says where each image lies; a changed file is read checked ----

def _direct_and_cached(root, network="tactile", hw=(24, 30)):
    from clothcli.learn.datasets import collect_samples, make_dataset, prepare_samples

    with Catalog.open(root, create=False) as catalog:
        samples = collect_samples(catalog, load_schema(), network)
    out = []
    for use_cache in (False, True):
        prepared = prepare_samples(root, network, samples, hw, use_cache)
        ds = make_dataset(network, root, prepared.samples, prepared.cache, hw, True, 5)
        ds.set_epoch(1)
        out.append(ds)
    return samples, out


@pytest.mark.parametrize("network", ["tactile", "video"])
def test_the_direct_loader_reads_format_2_images_without_opening_hdf5(store, network, monkeypatch):
    samples, (direct, cached) = _direct_and_cached(store, network)
    assert all(direct.files.entries[s.path].chunks for s in samples)

    def refused(*a, **k):
        raise AssertionError("an HDF5 open during the epoch")

    monkeypatch.setattr(h5py, "File", refused)
    monkeypatch.setattr(h5py.h5f, "open", refused)
    for i in range(len(samples)):
        assert torch.equal(direct[i][0], cached[i][0]), i


def test_the_direct_loader_reads_format_1_files_through_hdf5(tmp_path):
    root = make_learn_store(tmp_path / "v1", n_garments=2, iterations=2, n_frames=12, store_contact=False,
                            format_version=1)
    samples, (direct, cached) = _direct_and_cached(root, "video")
    assert not any(direct.files.entries[s.path].chunks for s in samples)  # deflate: no raw images to point at
    for i in range(len(samples)):
        assert torch.equal(direct[i][0], cached[i][0]), i


def test_a_recording_changed_after_the_probe_is_read_checked(tmp_path):
    """Its chunks overwritten after the probe pass: one line naming it (the checksum fails), never the
    garbage bytes as a training input."""
    from clothcli.errors import RecordingError

    root = make_learn_store(tmp_path / "d", n_garments=2, iterations=2, n_frames=12)
    samples, (direct, _) = _direct_and_cached(root)
    victim = root / samples[0].path
    before = victim.stat()
    _spoil_unused_frames(victim, used=set())  # every frame's chunk: the max-contact frame's too
    if victim.stat().st_mtime_ns == before.st_mtime_ns:  # a coarse clock: a change still moves the time
        import os
        os.utime(victim, ns=(before.st_atime_ns, before.st_mtime_ns + 1_000_000_000))
    with pytest.raises(RecordingError) as info:
        direct[0]
    assert str(info.value).startswith(f"{samples[0].path}: damaged recording")
    assert direct[1][0].shape == (3, 24, 30)  # the others still read


# ---- the checksum inference checks after a raw chunk read ------------------------------------------------

@pytest.mark.parametrize("shape", [(48, 64, 3), (7, 9, 3), (1,), (1023,), (2049,), (1025, 1025)])
def test_the_fletcher32_check_agrees_with_hdf5(tmp_path, shape):
    """Real chunks HDF5 wrote and checks: each passes; one changed byte (anywhere), or a swapped pair of
    words, fails, as it fails HDF5's own checked read."""
    from clothcli.store.recording import fletcher32_matches

    rng = np.random.default_rng(len(shape))
    data = rng.integers(0, 256, shape, dtype=np.uint8)
    data.ravel()[: min(9, data.size)] = 255  # sums that wrap
    path = tmp_path / "f.h5"
    with h5py.File(path, "w") as h5:
        h5.create_dataset("x", data=data, chunks=shape, fletcher32=True)
    with h5py.File(path, "r") as h5:
        _, blob = h5["x"].id.read_direct_chunk((0,) * len(shape))
    chunk = np.frombuffer(blob, np.uint8).copy()
    assert fletcher32_matches(chunk)
    stored = chunk[-4:].copy()
    chunk[-4:] = stored[[1, 0, 3, 2]]  # the byte-swapped checksum HDF5 1.6 wrote: accepted, as HDF5 does
    assert fletcher32_matches(chunk)
    chunk[-4:] = stored
    for at in {0, data.size // 2, data.size - 1}:
        bad = chunk.copy()
        bad[at] ^= 0x10
        assert not fletcher32_matches(bad), at
    if data.size >= 4 and (chunk[0:2] != chunk[2:4]).any():
        bad = chunk.copy()
        bad[[0, 1, 2, 3]] = bad[[2, 3, 0, 1]]  # same sum1, another sum2
        assert not fletcher32_matches(bad)


def test_inference_on_a_damaged_frame_is_one_line(store, tmp_path):
    from clothcli.errors import RecordingError

    src = _paths(store)[0]
    with h5py.File(src, "r") as h5:
        index, n = int(h5["verdict"].attrs["max_contact_index"]), h5["gelsight/frames"].shape[0]
    path = tmp_path / "damaged.h5"
    path.write_bytes(src.read_bytes())
    _spoil_unused_frames(path, used=set(range(n)) - {index})  # only the max-contact frame's chunk
    with pytest.raises(RecordingError) as info:
        predict_iteration(_model("tactile"), path)
    assert str(info.value).startswith(f"{path}: damaged recording") and "\n" not in str(info.value)
