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
#: Largest width x height x channels decoded (2^26: an 8192² grey sketch, a 4096² RGBA
#: texture), checked from the header before anything is decoded: a float32 copy stays under
#: 256 MiB, so no small file can make a reader allocate gigabytes.
MAX_SAMPLES = 1 << 26
#: The image formats a sketch or a texture can be, by their first bytes.
FORMATS = {"png": (b"\x89PNG\r\n\x1a\n",), "jpeg": (b"\xff\xd8\xff",),
           "tiff": (b"II*\x00", b"MM\x00*")}


def sniff(path: str) -> str:
    """The format of an image file from its first bytes (png, jpeg, tiff, webp). Only real,
    regular files are opened; names in OpenImageIO's plugin syntax ("file.null?RES=...") and
    other formats are refused with ValueError naming the file."""
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path}: no such image file")
    if not os.path.isfile(path):
        raise ValueError(f"{path}: not a regular file")
    if "?" in os.path.basename(path):
        raise ValueError(f"{path}: image file names may not contain '?' (OpenImageIO would read "
                         "it as plugin options); rename the file")
    try:
        with open(path, "rb") as f:
            head = f.read(12)
    except OSError as exc:
        raise OSError(f"{path}: cannot read ({exc.strerror})") from None
    for name, magics in FORMATS.items():
        if any(head.startswith(m) for m in magics):
            return name
    if head[:4] == b"RIFF" and head[8:12] == b"WEBP":
        return "webp"
    raise ValueError(f"{path}: not a PNG, JPEG, TIFF or WebP image")


def check_samples(w: int, h: int, c: int, path: str) -> None:
    if w <= 0 or h <= 0 or c <= 0:
        raise ValueError(f"{path}: the image is empty ({w}x{h}, {c} channels)")
    if max(w, h) > MAX_SIDE or w * h * c > MAX_SAMPLES:
        raise ValueError(f"{path}: the image is {w}x{h} with {c} channels; at most "
                         f"{MAX_SIDE} pixels per side and {MAX_SAMPLES} samples "
                         "(width x height x channels) are read")


def _imageio_or_refuse(path, fmt):
    io = _native.load_imageio()
    if io is None:
        raise ValueError(f"{path}: a {fmt.upper()} image; this installation reads PNG only "
                         "(convert the image to PNG, or pass its pixels as an array)")
    return io


def read_image(path: os.PathLike | str) -> np.ndarray:
    """The pixels of an image file (PNG always; JPEG, TIFF, WebP with ``_imageio``), refused
    before decoding when larger than MAX_SAMPLES."""
    path = os.fspath(path)
    fmt = sniff(path)
    if fmt == "png":
        w, h, c = _png.read_png_size(path)
        check_samples(w, h, c, path)
        return _png.read_png(path, native=_native.load())
    io = _imageio_or_refuse(path, fmt)
    w, h, c = io.read_image_size(path, fmt)
    check_samples(w, h, c, path)
    return np.asarray(io.read_image(path, fmt))


def read_image_size(path: os.PathLike | str) -> tuple[int, int, int]:
    """(width, height, channels) from the header, nothing decoded."""
    path = os.fspath(path)
    fmt = sniff(path)
    if fmt == "png":
        return tuple(_png.read_png_size(path))
    return tuple(_imageio_or_refuse(path, fmt).read_image_size(path, fmt))


def write_image(image: np.ndarray, path: os.PathLike | str, level: int = 1) -> None:
    """Write an 8-bit image atomically. PNG (zlib ``level``, 1 = fast) needs no image library;
    other extensions need ``_imageio``."""
    path = os.fspath(path)
    if path.lower().endswith(".png"):
        _png.write_png(path, np.asarray(image, np.float32), level=level, native=_native.load())
        return
    _imageio_or_refuse(path).write_image(np.ascontiguousarray(image, np.float32), path)
