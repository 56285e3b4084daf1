"""Shared fixtures of the Python package's tests: the CLI they compare against, a small
dataset config (the bundled scene, the bundled shoe and ../shared's glTF shoe), and
independent readers of the files (Pillow, OpenEXR, NumPy), so that a frame from
``arsynth.stream`` or ``arsynth.open`` is checked against the files as other tools read them."""

import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import OpenEXR
import pytest
from PIL import Image

REPO = pathlib.Path(__file__).resolve().parents[2]
SHARED = REPO.parent / "shared"
GLTF_SHOE = SHARED / "assets" / "meshes" / "materials-variants-shoe" / "MaterialsVariantsShoe.gltf"
BUNDLED_SHOE = REPO / "meshes" / "procedural-shoe" / "shoe.obj"
# The frame's files besides its labels, by the key arsynth's frame dicts give them.
ARRAY_KEYS = ("rgb", "mask", "nocs", "depth")
TARGET_KEYS = ("heatmap", "offsets", "shape")


def arsynth_bin() -> pathlib.Path:
    """The CLI the tests compare with: $ARSYNTH_BIN (cargo test sets it), else the release build."""
    path = pathlib.Path(os.environ.get("ARSYNTH_BIN", REPO / "target" / "release" / "arsynth"))
    if not path.exists():
        pytest.fail(f"no arsynth binary at {path}: run `cargo build --release` (or set ARSYNTH_BIN)")
    return path


def cli(*args, check=True, **kwargs) -> subprocess.CompletedProcess:
    r = subprocess.run([str(arsynth_bin()), *map(str, args)], capture_output=True, text=True, **kwargs)
    if check and r.returncode != 0:
        pytest.fail(f"arsynth {' '.join(map(str, args))} failed ({r.returncode}):\n{r.stderr}")
    return r


def config_toml(sequences=2, frames=3, seed=5, extra="") -> str:
    """The test dataset: the bundled scene, two shoes (one the shared glTF), PNG RGB and the
    MobilePose targets, small enough for a software GPU."""
    if not GLTF_SHOE.exists():
        pytest.fail(f"these tests need ../shared (the glTF shoe {GLTF_SHOE})")
    return f"""seed = {seed}

[[meshes]]
path = "{BUNDLED_SHOE}"

[[meshes]]
path = "{GLTF_SHOE}"

[sequences]
per_scene = {sequences}
frames = {frames}

[output]
rgb_format = "png"
targets = "mobilepose"
{extra}"""


def run_python(script: str, *, env=None, cwd=None, timeout=600, obey_permissions=False) -> subprocess.CompletedProcess:
    """`script` in a fresh interpreter of this venv (signals, forks and permissions are
    tested there, away from pytest's own process). `obey_permissions`: as root too (which
    CI is), without the capabilities that let root write where a folder's mode says no."""
    full_env = dict(os.environ)
    full_env.update(env or {})
    command = [sys.executable, "-c", script]
    if obey_permissions and os.geteuid() == 0:
        command = ["setpriv", "--bounding-set", "-dac_override,-dac_read_search", *command]
    return subprocess.run(command, capture_output=True, text=True, env=full_env, cwd=cwd, timeout=timeout)


@pytest.fixture(scope="session")
def cli_dataset(tmp_path_factory):
    """(config file, the dataset the CLI wrote from it)."""
    root = tmp_path_factory.mktemp("cli")
    config = root / "config.toml"
    config.write_text(config_toml())
    out = root / "dataset"
    cli("generate", "--quiet", "--config", config, "--out", out)
    return config, out


def frame_files(dataset: pathlib.Path):
    """Every frame's labels file, in the manifest's order (sequences, then frames)."""
    manifest = json.loads((dataset / "manifest.json").read_text())
    for s in manifest["sequences"]:
        for i in range(s["frames"]):
            yield dataset / s["scene"] / s["sequence"] / f"{i:06}.labels.json"


def read_files(labels_path: pathlib.Path) -> dict:
    """A frame's files as other tools read them: Pillow for the PNGs, OpenEXR for the EXRs,
    NumPy for the targets, json for the labels."""
    labels = json.loads(labels_path.read_text())
    d = labels_path.parent
    stem = labels_path.name.split(".")[0]
    with OpenEXR.File(str(d / f"{stem}.nocs.exr")) as f:
        nocs = np.asarray(f.channels()["RGB"].pixels).astype(np.float32)
    with OpenEXR.File(str(d / f"{stem}.depth.exr")) as f:
        depth = np.asarray(f.channels()["Z"].pixels, dtype=np.float32)
    frame = {
        "rgb": np.asarray(Image.open(d / labels["image"]["file"]).convert("RGB")),
        "mask": np.asarray(Image.open(d / f"{stem}.mask.png")).astype(np.uint16),
        "nocs": nocs,
        "depth": depth,
        "labels": labels,
    }
    for key in TARGET_KEYS:
        path = d / f"{stem}.{key}.npy"
        if path.exists():
            frame[key] = np.load(path)
    return frame


def assert_same_frame(got: dict, want: dict, where: str):
    assert got["labels"] == want["labels"], f"{where}: labels differ"
    for key in ARRAY_KEYS + TARGET_KEYS:
        if key not in want:
            assert key not in got, f"{where}: {key} given, but no file"
            continue
        g, w = got[key], want[key]
        assert g.dtype == w.dtype and g.shape == w.shape, f"{where}: {key} is {g.dtype}{g.shape}, the file {w.dtype}{w.shape}"
        assert np.array_equal(g, w), f"{where}: {key} differs in {int((g != w).sum())} values"
