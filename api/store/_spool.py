"""Frame spools: frames appended to a chunked HDF5 dataset on disk as a camera delivers them.

An acquisition never holds its whole stack in memory: each block of frames
goes to ``<data>/uploads/.tmp-<pid>-<token>-spool.h5`` (one HDF5 chunk per frame, the
dataset grown as blocks come), and the finished stack is read back lazily
(``acquisition.LazyFrames``) while the store writes the trial's recording
from it, 64 frames at a time. The spool is the server's own file, named as
a temporary of its process (:func:`api.core.temporary_name`, like an upload
in flight): it is removed when the spool is closed, and by the store's
recovery if the process died holding it.
"""

from __future__ import annotations

import os
from pathlib import Path

import h5py
import numpy as np

import acquisition
from api.core import temporary_name

SPOOL_DIR = "uploads"


class FrameSpool:
    """Frames of one acquisition on disk (use as a context manager).

    Parameters
    ----------
    data_dir : path
        The store's data directory; the spool lives in its ``uploads/``.
    """

    def __init__(self, data_dir) -> None:
        directory = Path(data_dir) / SPOOL_DIR
        directory.mkdir(parents=True, exist_ok=True)
        self.path = temporary_name(directory / "spool.h5")
        self._file = h5py.File(self.path, "w")
        self._data = None

    def __enter__(self) -> FrameSpool:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    @property
    def n_frames(self) -> int:
        """Frames appended so far."""
        return 0 if self._data is None else int(self._data.shape[0])

    def append(self, block: np.ndarray) -> None:
        """Append ``(n, rows, cols)`` frames (every block with the first one's shape and dtype)."""
        block = np.asarray(block)
        if block.ndim != 3:
            raise ValueError(f"`block` must be an (n, rows, cols) array, got shape {block.shape}")
        if self._data is None:
            self._data = self._file.create_dataset(
                "frames", shape=(0, *block.shape[1:]), maxshape=(None, *block.shape[1:]),
                dtype=block.dtype, chunks=(1, *block.shape[1:]))
        elif block.shape[1:] != self._data.shape[1:] or block.dtype != self._data.dtype:
            raise ValueError(f"a block of frames {block.shape[1:]} {block.dtype} after frames "
                             f"{self._data.shape[1:]} {self._data.dtype}: the camera changed "
                             "its frame size during the recording")
        start = self._data.shape[0]
        self._data.resize(start + block.shape[0], axis=0)
        self._data[start:] = block

    def frames(self) -> acquisition.LazyFrames:
        """The spooled stack, read back from disk on demand (valid until :meth:`close`)."""
        if self._data is None:
            raise ValueError("the spool holds no frames")
        self._file.flush()
        data = self._data
        return acquisition.LazyFrames(lambda start, stop: data[start:stop], data.shape[0],
                                      data.shape[1:], data.dtype)

    def close(self) -> None:
        """Close and remove the spool file (idempotent)."""
        if self._file.id.valid:
            self._file.close()
        try:
            os.unlink(self.path)
        except FileNotFoundError:
            pass
