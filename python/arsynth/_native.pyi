"""Type stubs of arsynth's native module (Rust, PyO3). Use the documented API of the
``arsynth`` package, which wraps these."""

from typing import Any, Dict, List, Optional, Tuple

__version__: str

def generate(
    config_path: Optional[str] = None,
    config_json: Optional[str] = None,
    base: Optional[str] = None,
    out: Optional[str] = None,
    seed: Optional[int] = None,
    shard: Optional[str] = None,
    threads: Optional[int] = None,
    quiet: bool = False,
) -> Tuple[str, str]:
    """Runs ``arsynth generate`` on a thread of its own, Python's interrupts checked between
    frames; the dataset folder and the CLI's report."""

def stream(
    config_path: Optional[str] = None,
    config_json: Optional[str] = None,
    base: Optional[str] = None,
    seed: Optional[int] = None,
    shard: Optional[str] = None,
    frames: Optional[int] = None,
    epoch: int = 0,
) -> Stream:
    """Checks the config's inputs, then renders its frames on a thread of its own."""

def set_bundled_root(path: str) -> bool:
    """Where the wheel keeps the bundled scene and shoe; False when set already."""

def epoch_seed(seed: int, epoch: int) -> int:
    """The seed of ``epoch`` (``seed`` itself for epoch 0)."""

def _after_fork_in_child() -> None:
    """Registered with ``os.register_at_fork``: a forked child of a process that rendered
    refuses to render (its parent's threads are not copied)."""

class Stream:
    """Frames rendered in this process; closing (or dropping) it stops the rendering thread."""

    def __len__(self) -> int: ...
    def __iter__(self) -> Stream: ...
    def __next__(self) -> Dict[str, Any]: ...
    def close(self) -> None:
        """Stops rendering between frames and waits for the thread."""

class Dataset:
    """A finished dataset's frames, decoded in Rust without the GIL."""

    root: str
    def __init__(self, path: str) -> None: ...
    def __len__(self) -> int: ...
    def read(self, index: int) -> Dict[str, Any]:
        """Frame ``index`` (0 ≤ index < len)."""
    def read_many(self, indices: List[int]) -> List[Dict[str, Any]]:
        """Frames ``indices``, decoded side by side."""
