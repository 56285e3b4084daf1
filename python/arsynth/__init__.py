"""arsynth from Python: make Synthetic-3D datasets, read them back as NumPy arrays, and stream
freshly rendered frames into a training loop without writing a file.

The same Rust code as the ``arsynth`` command line runs underneath (``arsynth._native``):
``generate`` writes the bytes ``arsynth generate`` writes, and a streamed frame equals the
frame ``generate`` writes for the same config and seed.

A frame is a dict:

- ``rgb``: uint8 H×W×3 (the image before it is encoded: a PNG file's pixels);
- ``mask``: uint16 H×W instance ids (0: none), as the mask PNG holds them;
- ``nocs``: float32 H×W×3, the NOCS EXR's values (0 where no object is);
- ``depth``: float32 H×W, −Z in metres (0 where nothing was rendered);
- ``labels``: the frame's labels JSON as a dict;
- ``heatmap``, ``offsets``, ``shape``: the MobilePose targets (float32), where the config
  writes them (``output.targets``);
- ``sequence`` (``"scene/sequence"``) and ``index``: where the frame is in its dataset.
"""

from __future__ import annotations

import json
import logging
import os
import pathlib
from typing import Any, Dict, Iterator, List, Mapping, Optional, Sequence, Tuple, Union

from . import _native

__all__ = ["generate", "open", "stream", "Dataset", "Stream", "Frame", "epoch_seed"]
__version__: str = _native.__version__

#: A frame: NumPy arrays and the labels dict (see the module's docstring).
Frame = Dict[str, Any]
#: A config: a TOML file's path, a dict with the TOML's structure, or None for the bundled defaults.
ConfigLike = Union[str, "os.PathLike[str]", Mapping[str, Any], None]
#: A shard: ``"INDEX/COUNT"`` or ``(index, count)``.
ShardLike = Union[str, Tuple[int, int], None]

_log = logging.getLogger("arsynth")

# The wheel carries the bundled scene and shoe; a clone's source tree has them above.
_BUNDLED = pathlib.Path(__file__).resolve().parent / "bundled"
if (_BUNDLED / "scenes").is_dir():
    _native.set_bundled_root(str(_BUNDLED))

# A process forked after arsynth's threads started (a DataLoader worker of a parent that
# rendered or read frames) cannot use them: the native module then says so instead of hanging.
if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_native._after_fork_in_child)


def _config_args(config: ConfigLike) -> Dict[str, Any]:
    """The native call's config arguments: a file's path, or the dict as JSON with the working
    folder its relative paths start from."""
    if config is None:
        return {}
    if isinstance(config, Mapping):
        return {"config_json": json.dumps(config, default=_json_default), "base": os.getcwd()}
    if isinstance(config, (str, os.PathLike)):
        return {"config_path": os.fspath(config)}
    raise TypeError(f"config must be a path, a dict or None, not {type(config).__name__}")


def _json_default(value: Any) -> Any:
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, tuple):
        return list(value)
    raise TypeError(f"config value {value!r} ({type(value).__name__}) has no TOML form")


def _shard(shard: ShardLike) -> Optional[str]:
    if shard is None or isinstance(shard, str):
        return shard
    index, count = shard
    return f"{int(index)}/{int(count)}"


def epoch_seed(seed: int, epoch: int) -> int:
    """The seed ``stream(..., epoch=epoch)`` renders with: ``seed`` itself for epoch 0, a
    different 64-bit seed for each other epoch, so that online generation gives new frames
    every epoch and epoch 0 equals ``arsynth generate`` with that seed."""
    return _native.epoch_seed(int(seed), int(epoch))


def generate(
    config: ConfigLike = None,
    out: Union[str, "os.PathLike[str]", None] = None,
    seed: Optional[int] = None,
    shard: ShardLike = None,
    threads: Optional[int] = None,
) -> pathlib.Path:
    """Generate a Synthetic-3D dataset, as ``arsynth generate`` does, and return its folder.

    ``config`` is a TOML file's path, a dict with the TOML's structure (its relative paths
    start from the working folder) or None (the bundled scene and shoe). ``out``, ``seed``,
    ``shard`` (``"I/N"`` or ``(i, n)``) and ``threads`` override the config as the CLI's flags do.
    It writes the same bytes as the CLI, resumes what an earlier run left (its journal) and
    shows the CLI's progress bar when stderr is a terminal. Raises ``ValueError`` for a bad
    config or input (the CLI's message), ``RuntimeError`` when no GPU adapter opens (with the
    install hint), ``KeyboardInterrupt`` after Ctrl-C, once the frames in flight are written.
    """
    folder, report = _native.generate(
        **_config_args(config),
        out=None if out is None else os.fspath(out),
        seed=seed,
        shard=_shard(shard),
        threads=threads,
    )
    _log.info("%s", report)
    return pathlib.Path(folder)


class Dataset:
    """A finished (or merged) Synthetic-3D dataset's frames, in its manifest's order.

    Supports ``len()``, indexing (negative indices and slices too) and iteration; each frame is
    a dict (see the module's docstring). Frames decode in Rust, side by side, without the GIL.
    """

    def __init__(self, path: Union[str, "os.PathLike[str]"]) -> None:
        self._native = _native.Dataset(os.fspath(path))

    @property
    def root(self) -> pathlib.Path:
        """The dataset's folder."""
        return pathlib.Path(self._native.root)

    def __len__(self) -> int:
        return len(self._native)

    def __getitem__(self, index: Union[int, slice]) -> Union[Frame, List[Frame]]:
        if isinstance(index, slice):
            return self.read_many(range(*index.indices(len(self))))
        i = int(index)
        n = len(self)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError(f"frame {index} of a dataset of {n} frames")
        return self._native.read(i)

    def read_many(self, indices: Sequence[int]) -> List[Frame]:
        """The frames at ``indices``, decoded side by side."""
        n = len(self)
        wanted = [int(i) + n if int(i) < 0 else int(i) for i in indices]
        for i in wanted:
            if not 0 <= i < n:
                raise IndexError(f"frame {i} of a dataset of {n} frames")
        return self._native.read_many(wanted)

    def __iter__(self) -> Iterator[Frame]:
        chunk = max(2, os.cpu_count() or 2)
        for start in range(0, len(self), chunk):
            yield from self.read_many(range(start, min(start + chunk, len(self))))

    def __repr__(self) -> str:
        return f"arsynth.Dataset({str(self.root)!r}, {len(self)} frames)"


def open(path: Union[str, "os.PathLike[str]"]) -> Dataset:  # noqa: A001 (arsynth.open, as in the CLI's vocabulary)
    """Open the finished Synthetic-3D dataset in ``path``. Raises ``ValueError`` when the folder
    is not one (the CLI's "no arsynth dataset" reason), or is unfinished."""
    return Dataset(path)


class Stream:
    """Frames rendered in this process as they are asked for, in order, with no file written.

    Iterate over it, or use it as a context manager: leaving the ``with`` block (or
    ``close()``) stops the rendering between frames and waits for its thread. ``len()`` is
    the number of frames it will yield.
    """

    def __init__(self, native: Any) -> None:
        self._native = native

    def __iter__(self) -> "Stream":
        return self

    def __next__(self) -> Frame:
        return next(self._native)

    def __len__(self) -> int:
        return len(self._native)

    def close(self) -> None:
        """Stop rendering (between frames) and wait for the rendering thread to end."""
        self._native.close()

    def __enter__(self) -> "Stream":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def stream(
    config: ConfigLike = None,
    seed: Optional[int] = None,
    shard: ShardLike = None,
    frames: Optional[int] = None,
    epoch: int = 0,
) -> Stream:
    """Render the dataset ``config`` describes in this process and yield its frames, writing no
    file (no temporary dataset either).

    Deterministic: frame k equals frame k that ``arsynth generate`` writes for the same
    config and seed (labels, mask, NOCS and depth exactly; ``rgb`` equals the
    ``rgb_format = "png"`` image). ``shard`` (``"I/N"`` or ``(i, n)``) renders only that
    shard's sequences, as ``generate --shard`` does; ``frames`` stops after that many frames;
    ``epoch`` > 0 changes the seed (the config's, or ``seed``; :func:`epoch_seed`), for new
    frames every epoch.
    Raises ``ValueError`` for a bad config or input at once; ``RuntimeError`` while
    iterating when no GPU adapter opens.
    """
    if int(epoch) < 0:
        raise ValueError(f"epoch must be 0 or more, not {epoch}")
    if frames is not None and int(frames) < 0:
        raise ValueError(f"frames must be 0 or more, not {frames}")
    native = _native.stream(**_config_args(config), seed=seed, shard=_shard(shard), frames=frames, epoch=int(epoch))
    return Stream(native)
