"""`arsynth.stream`, `arsynth.open` and `arsynth.generate` against the CLI's files, frame by
frame: labels, mask, NOCS, depth, PNG RGB and the MobilePose targets."""

import json

import numpy as np
import pytest

import arsynth
from conftest import assert_same_frame, cli, config_toml, frame_files, read_files


def test_stream_equals_the_cli_frame_by_frame(cli_dataset):
    config, dataset = cli_dataset
    files = list(frame_files(dataset))
    frames = arsynth.stream(config)
    assert len(frames) == len(files) == 6
    n = 0
    for frame, labels in zip(frames, files):
        where = f"frame {n} ({labels})"
        assert f"{frame['sequence']}/{frame['index']:06}.labels.json" == str(labels.relative_to(dataset)), where
        assert_same_frame(frame, read_files(labels), where)
        n += 1
    assert n == len(files)
    # Both shoes were placed: the glTF one is in the comparison.
    meshes = {o["mesh"] for f in files for o in json.loads(f.read_text())["objects"]}
    assert len(meshes) == 2, meshes


def test_a_config_dict_is_the_same_config_as_its_file(cli_dataset, tmp_path):
    config, dataset = cli_dataset
    import tomllib

    as_dict = tomllib.loads(config.read_text())
    first = next(iter(frame_files(dataset)))
    with arsynth.stream(as_dict, frames=1) as frames:
        (frame,) = list(frames)
    assert_same_frame(frame, read_files(first), "the first frame, config as a dict")


def test_open_equals_the_files(cli_dataset):
    _, dataset = cli_dataset
    files = list(frame_files(dataset))
    opened = arsynth.open(dataset)
    assert len(opened) == len(files)
    for k, labels in enumerate(files):
        assert_same_frame(opened[k], read_files(labels), f"frame {k}")
    # Negative indices, slices and iteration give the same frames.
    assert opened[-1]["labels"] == opened[len(files) - 1]["labels"]
    assert [f["labels"] for f in opened[2:5]] == [opened[k]["labels"] for k in range(2, 5)]
    assert [f["index"] for f in opened] == [f["index"] for f in opened.read_many(range(len(files)))]
    with pytest.raises(IndexError):
        opened[len(files)]


def test_generate_writes_the_cli_bytes(cli_dataset, tmp_path):
    """Every file, the manifest and checksums included (the journals in .arsynth/ aside)."""
    config, dataset = cli_dataset
    out = arsynth.generate(config, out=tmp_path / "py")
    assert out == tmp_path / "py"

    def files(root):
        return sorted(p.relative_to(root) for p in root.rglob("*") if p.is_file() and ".arsynth" not in p.relative_to(root).parts)

    ours, theirs = files(out), files(dataset)
    assert ours == theirs and len(ours) >= 6 * 8 + 1
    for rel in ours:
        assert (out / rel).read_bytes() == (dataset / rel).read_bytes(), rel


def test_shards_of_a_stream_partition_it(cli_dataset):
    config, dataset = cli_dataset
    whole = {str(p.relative_to(dataset)): json.loads(p.read_text()) for p in frame_files(dataset)}
    seen = {}
    for shard in [(0, 2), "1/2"]:
        for frame in arsynth.stream(config, shard=shard):
            key = f"{frame['sequence']}/{frame['index']:06}.labels.json"
            assert key not in seen, f"{key} twice"
            seen[key] = frame["labels"]
    assert seen == whole


def test_frames_stops_a_stream_and_epochs_change_it(tmp_path):
    config = tmp_path / "config.toml"
    config.write_text(config_toml(sequences=1, frames=3, seed=11))
    first = [f["labels"] for f in arsynth.stream(config, frames=2)]
    assert len(first) == 2
    again = [f["labels"] for f in arsynth.stream(config, frames=2, epoch=0)]
    assert again == first
    other = [f["labels"] for f in arsynth.stream(config, frames=2, epoch=1)]
    assert [o["objects"] for o in other] != [f["objects"] for f in first]
    # Epoch 1 is the seed epoch_seed gives: the same frames as that seed at epoch 0.
    assert [f["labels"] for f in arsynth.stream(config, frames=2, seed=arsynth.epoch_seed(11, 1))] == other
    assert arsynth.epoch_seed(11, 0) == 11


def test_a_streamed_frame_is_what_the_arrays_say(cli_dataset):
    """The frame dict's own geometry: the mask's ids are the labels' objects, NOCS lies in the
    unit cube where the mask is, depth is positive exactly there."""
    config, _ = cli_dataset
    with arsynth.stream(config, frames=3) as frames:
        for frame in frames:
            h, w = frame["mask"].shape
            assert frame["rgb"].shape == (h, w, 3) and frame["rgb"].dtype == np.uint8
            ids = set(np.unique(frame["mask"])) - {0}
            assert ids <= {o["id"] for o in frame["labels"]["objects"]}
            covered = frame["mask"] > 0
            assert (frame["depth"][covered] > 0).all() and (frame["depth"][~covered] == 0).all()
            assert (frame["nocs"][covered] >= 0).all() and (frame["nocs"][covered] <= 1).all()
