"""Image files for the runtime: PNG without any image library, other formats through
``facesketch._imageio`` (OpenImageIO) where a source build has it. bpy-free.

Arrays are float32 H x W x C, 0..1, top row first. Blender reads and writes images itself and
hands pixels to the core as arrays; this module serves the command line, scripts and the files
of the model bundle.
"""

from __future__ import annotations

import os

import numpy as np

from . import native as _native
from . import png as _png

#: Largest width or height accepted (as the native reader's kMaxImageSide).
MAX_SIDE = 16384


def _imageio_or_refuse(path):
    io = _native.load_imageio()
    if io is None:
        raise ValueError(f"{path}: not a PNG file; this installation reads PNG only (convert the "
                         "image to PNG, or pass its pixels as an array)")
    return io


def read_image(path: os.PathLike | str) -> np.ndarray:
    """The pixels of an image file (PNG always; JPEG, TIFF, ... with ``_imageio``)."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"{path}: no such image file")
    if _png.is_png(path):
        return _png.read_png(path, native=_native.load())
    return np.asarray(_imageio_or_refuse(path).read_image(path))


def read_image_size(path: os.PathLike | str) -> tuple[int, int, int]:
    """(width, height, channels) from the header, nothing decoded."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"{path}: no such image file")
    if _png.is_png(path):
        return tuple(_png.read_png_size(path))
    return tuple(_imageio_or_refuse(path).read_image_size(path))


def write_image(image: np.ndarray, path: os.PathLike | str, level: int = 1) -> None:
    """Write an 8-bit image atomically. PNG (zlib ``level``, 1 = fast) needs no image library;
    other extensions need ``_imageio``."""
    path = os.fspath(path)
    if path.lower().endswith(".png"):
        _png.write_png(path, np.asarray(image, np.float32), level=level, native=_native.load())
        return
    _imageio_or_refuse(path).write_image(np.ascontiguousarray(image, np.float32), path)
