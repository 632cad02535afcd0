"""PNG reading and writing without OpenImageIO (bpy-free: numpy, zlib and struct only).

Python's zlib does the (de)compression; the scanline (un)filtering, which is slow in Python, is
done by the compiled module when the caller passes it as ``native`` (its ``png_unfilter`` and
``png_filter``), else by numpy (vectorised except the Average and Paeth rows of a decode, which
take a Python loop per byte: correct but slow).

Every file read is validated (signature, chunk lengths, CRCs, IHDR fields, chunk order, the
pixel count before anything is decompressed, the exact decompressed size); every problem is a
one-line ``ValueError("<path>: <what is wrong>")``.
"""

from __future__ import annotations

import os
import struct
import tempfile
import zlib
from typing import NamedTuple

import numpy as np

MAX_PIXELS = 16384 * 16384
"""Largest width·height read or written; larger images are refused before any decompression."""

SIGNATURE = b"\x89PNG\r\n\x1a\n"

# Colour type -> (samples per pixel, allowed bit depths).
_COLOUR_TYPES = {0: (1, (1, 2, 4, 8, 16)), 2: (3, (8, 16)), 3: (1, (1, 2, 4, 8)),
                 4: (2, (8, 16)), 6: (4, (8, 16))}
_COLOUR_NAMES = {0: "grey", 2: "RGB", 3: "palette", 4: "grey+alpha", 6: "RGBA"}
# Adam7 passes: (x0, y0, dx, dy).
_ADAM7 = ((0, 0, 8, 8), (4, 0, 8, 8), (0, 4, 4, 8), (2, 0, 4, 4), (0, 2, 2, 4), (1, 0, 2, 2),
          (0, 1, 1, 2))
# The filters write_png uses: Sub (1) on the first row, Up (2) on the others. On the MakeHuman
# skin textures at zlib level 1 this is 22 % smaller than no filter and about 3 % larger than the
# best single filter (Average); it does not inflate line art as Average and Paeth do, and it
# unfilters fast even in numpy (both types are vectorised there).
_WRITE_FILTER, _WRITE_FIRST_ROW_FILTER = 2, 1
_IDAT_CHUNK = 1 << 24  # bytes of compressed data per IDAT chunk written


class PngHeader(NamedTuple):
    """The IHDR fields of a PNG file."""

    width: int
    height: int
    bit_depth: int
    colour_type: int
    interlaced: bool


def is_png(path: os.PathLike | str) -> bool:
    """Whether the file starts with the 8-byte PNG signature (False for a missing file)."""
    try:
        with open(path, "rb") as f:
            return f.read(8) == SIGNATURE
    except OSError:
        return False


def _parse_header(path: str, head: bytes, file_size: int, limit: bool = True) -> PngHeader:
    """Signature and IHDR (the first 33 bytes of the file), fully checked; with `limit`, an
    image of more than MAX_PIXELS pixels is refused."""
    if len(head) < 8 or head[:8] != SIGNATURE:
        raise ValueError(f"{path}: not a PNG file (bad signature)")
    if len(head) < 33:
        raise ValueError(f"{path}: truncated: {file_size} bytes, too short for the IHDR chunk")
    length, chunk = struct.unpack(">I4s", head[8:16])
    if chunk != b"IHDR" or length != 13:
        raise ValueError(f"{path}: the first chunk must be a 13-byte IHDR, found {chunk!r} of "
                         f"{length} bytes")
    if zlib.crc32(head[12:29]) != struct.unpack(">I", head[29:33])[0]:
        raise ValueError(f"{path}: CRC mismatch in chunk IHDR")
    w, h, depth, ctype, compression, filtering, interlace = struct.unpack(">IIBBBBB", head[16:29])
    if not (0 < w < 2**31 and 0 < h < 2**31):
        raise ValueError(f"{path}: invalid image size {w}x{h} in IHDR")
    if limit and w * h > MAX_PIXELS:
        raise ValueError(f"{path}: image is {w}x{h} = {w * h} pixels, more than the supported "
                         f"{MAX_PIXELS}")
    if ctype not in _COLOUR_TYPES:
        raise ValueError(f"{path}: invalid colour type {ctype} in IHDR")
    if depth not in _COLOUR_TYPES[ctype][1]:
        raise ValueError(f"{path}: bit depth {depth} is invalid for colour type {ctype} "
                         f"({_COLOUR_NAMES[ctype]})")
    if compression != 0 or filtering != 0:
        raise ValueError(f"{path}: unknown compression method {compression} or filter method "
                         f"{filtering} in IHDR")
    if interlace not in (0, 1):
        raise ValueError(f"{path}: unknown interlace method {interlace} in IHDR")
    return PngHeader(w, h, depth, ctype, interlace == 1)


def _check_chunk_head(path: str, pos: int, length: int, ctype: bytes, file_size: int) -> None:
    if not all(65 <= c <= 90 or 97 <= c <= 122 for c in ctype):
        raise ValueError(f"{path}: invalid chunk type {ctype!r} at offset {pos}")
    if length >= 2**31:
        raise ValueError(f"{path}: chunk {ctype.decode()} at offset {pos} has an invalid length "
                         f"{length}")
    if pos + 12 + length > file_size:
        raise ValueError(f"{path}: truncated: chunk {ctype.decode()} at offset {pos} needs "
                         f"{12 + length} bytes, the file has {file_size - pos} left")


def _chunks(path: str, buf: memoryview):
    """(type, data, offset) of every chunk after IHDR up to and including IEND, lengths and CRCs
    checked."""
    size, pos = len(buf), 33
    while True:
        if pos + 12 > size:
            raise ValueError(f"{path}: truncated: no IEND chunk (the file ends at {size} bytes)")
        length, ctype = struct.unpack(">I4s", buf[pos:pos + 8])
        _check_chunk_head(path, pos, length, ctype, size)
        body = buf[pos + 4:pos + 8 + length]
        (crc,) = struct.unpack(">I", buf[pos + 8 + length:pos + 12 + length])
        if zlib.crc32(body) != crc:
            raise ValueError(f"{path}: CRC mismatch in chunk {ctype.decode()} at offset {pos}")
        yield ctype, body[4:], pos
        if ctype == b"IEND":
            return
        pos += 12 + length


def _row_bytes(width: int, bits_per_pixel: int) -> int:
    return (width * bits_per_pixel + 7) // 8


def _passes(hdr: PngHeader):
    """(x0, y0, dx, dy, width, height) of each non-empty pass (one for a non-interlaced file)."""
    if not hdr.interlaced:
        return [(0, 0, 1, 1, hdr.width, hdr.height)]
    out = []
    for x0, y0, dx, dy in _ADAM7:
        pw = (hdr.width - x0 + dx - 1) // dx if hdr.width > x0 else 0
        ph = (hdr.height - y0 + dy - 1) // dy if hdr.height > y0 else 0
        if pw and ph:
            out.append((x0, y0, dx, dy, pw, ph))
    return out


def read_png_size(path: os.PathLike | str) -> tuple[int, int, int]:
    """(width, height, channels) from the header, nothing decompressed: the IHDR, plus the chunk
    headers before the image data to see whether a tRNS chunk adds an alpha channel (channels
    are those read_png returns). Images larger than MAX_PIXELS are reported, not refused (the
    caller decides). Raises ValueError naming the file for an invalid header."""
    path = os.fspath(path)
    with open(path, "rb") as f:
        file_size = os.fstat(f.fileno()).st_size
        hdr = _parse_header(path, f.read(33), file_size, limit=False)
        pos, has_trns = 33, False
        while True:
            head = f.read(8)
            if len(head) < 8:
                raise ValueError(f"{path}: truncated: no image data")
            length, ctype = struct.unpack(">I4s", head)
            _check_chunk_head(path, pos, length, ctype, file_size)
            if ctype in (b"IDAT", b"IEND"):
                break
            has_trns |= ctype == b"tRNS"
            pos += 12 + length
            f.seek(pos)
    samples = 3 if hdr.colour_type == 3 else _COLOUR_TYPES[hdr.colour_type][0]
    if has_trns and hdr.colour_type in (0, 2, 3):
        samples += 1
    return hdr.width, hdr.height, samples


def read_png(path: os.PathLike | str, native=None) -> np.ndarray:
    """Read a PNG file as float32 (H, W, C), top row first, values scaled to 0..1 (divided by
    2**bit_depth - 1; palette entries by 255).

    C is 1 (grey), 2 (grey+alpha), 3 (RGB) or 4 (RGBA). Palette images become RGB, or RGBA with
    a tRNS chunk; a grey or RGB image with a tRNS chunk gets an alpha channel (0 where the
    pixel equals the transparent colour, 1 elsewhere). All bit depths of the PNG specification
    and Adam7 interlacing are decoded. Gamma, colour profiles and other ancillary chunks are
    ignored (values as stored). ``native`` is the compiled module (its ``png_unfilter``); None
    uses numpy. Raises ValueError naming the file for anything invalid, including images of
    more than MAX_PIXELS pixels, refused before anything is decompressed; OSError for a file
    that cannot be opened.
    """
    path = os.fspath(path)
    with open(path, "rb") as f:
        file_size = os.fstat(f.fileno()).st_size
        hdr = _parse_header(path, f.read(33), file_size)
        f.seek(0)
        buf = memoryview(f.read())
    if len(buf) != file_size:
        raise ValueError(f"{path}: the file changed while it was read")
    ct, depth = hdr.colour_type, hdr.bit_depth
    palette = trns = None
    idat: list[memoryview] = []
    idat_done = False
    for ctype, body, pos in _chunks(path, buf):
        name = ctype.decode()
        if ctype == b"IDAT":
            if idat_done:
                raise ValueError(f"{path}: IDAT chunks are not consecutive (offset {pos})")
            idat.append(body)
            continue
        if idat:
            idat_done = True
        if ctype == b"IEND":
            if len(body):
                raise ValueError(f"{path}: IEND chunk is not empty")
        elif ctype in (b"PLTE", b"tRNS") and idat:
            raise ValueError(f"{path}: chunk {name} after the image data")
        elif ctype == b"PLTE":
            if palette is not None or trns is not None:
                raise ValueError(f"{path}: misplaced or repeated PLTE chunk")
            if ct in (0, 4):
                raise ValueError(f"{path}: PLTE chunk in a {_COLOUR_NAMES[ct]} image")
            if len(body) % 3 or not 3 <= len(body) <= 768:
                raise ValueError(f"{path}: invalid PLTE chunk length {len(body)}")
            palette = np.frombuffer(body, np.uint8).reshape(-1, 3)
        elif ctype == b"tRNS":
            if trns is not None:
                raise ValueError(f"{path}: repeated tRNS chunk")
            if ct == 3:
                if palette is None:
                    raise ValueError(f"{path}: tRNS chunk before PLTE")
                if len(body) > len(palette):
                    raise ValueError(f"{path}: tRNS chunk has {len(body)} entries, the palette "
                                     f"{len(palette)}")
                trns = np.frombuffer(body, np.uint8)
            elif ct in (0, 2):
                if len(body) != (2 if ct == 0 else 6):
                    raise ValueError(f"{path}: invalid tRNS chunk length {len(body)} for a "
                                     f"{_COLOUR_NAMES[ct]} image")
                trns = np.frombuffer(body, ">u2").astype(np.uint16)
            else:
                raise ValueError(f"{path}: tRNS chunk in a {_COLOUR_NAMES[ct]} image (it has "
                                 "alpha)")
        elif ctype == b"IHDR" or not (ctype[0] & 0x20):
            raise ValueError(f"{path}: unexpected critical chunk {name} at offset {pos}")
        # Other ancillary chunks are ignored.
    if not idat:
        raise ValueError(f"{path}: no image data (IDAT)")
    if ct == 3 and palette is None:
        raise ValueError(f"{path}: palette image without a PLTE chunk")
    if ct != 3:
        palette = None  # a suggested palette of an RGB image is not needed

    # Decompress exactly the expected number of bytes; a stream that inflates further is refused
    # after expected + 1 bytes (no decompression bomb).
    samples = _COLOUR_TYPES[ct][0]
    bits_per_pixel = samples * depth
    passes = _passes(hdr)
    expected = sum(ph * (1 + _row_bytes(pw, bits_per_pixel)) for *_, pw, ph in passes)
    raw = _inflate(path, idat, expected)

    # Unfilter each pass and unpack its samples into the image.
    dtype = np.uint16 if depth == 16 else np.uint8
    img = None
    offset = 0
    view = memoryview(raw)
    for x0, y0, dx, dy, pw, ph in passes:
        size = ph * (1 + _row_bytes(pw, bits_per_pixel))
        part = view[offset:offset + size]
        offset += size
        try:
            if native is not None:
                rows = native.png_unfilter(part, pw, ph, samples, depth)
            else:
                rows = _unfilter_numpy(part, pw, ph, bits_per_pixel)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None
        pix = _unpack(rows, pw, ph, samples, depth)
        if not hdr.interlaced:
            img = pix
        else:
            if img is None:
                img = np.empty((hdr.height, hdr.width, samples), dtype)
            img[y0::dy, x0::dx] = pix
    return _to_float(path, img, ct, depth, palette, trns)


def _inflate(path: str, idat: list[memoryview], expected: int) -> bytes:
    d = zlib.decompressobj()
    parts, total = [], 0
    try:
        for chunk in idat:
            if d.eof:
                if len(chunk):
                    raise ValueError(f"{path}: data after the end of the zlib stream")
                continue
            part = d.decompress(chunk, expected + 1 - total)
            total += len(part)
            if total > expected:
                raise ValueError(f"{path}: image data inflates beyond the expected {expected} "
                                 "bytes")
            parts.append(part)
    except zlib.error as exc:
        raise ValueError(f"{path}: corrupt image data (zlib: {exc})") from None
    if total < expected:
        raise ValueError(f"{path}: image data has {total} bytes, expected {expected}")
    if not d.eof:
        raise ValueError(f"{path}: the zlib stream of the image data is incomplete")
    if d.unused_data:
        raise ValueError(f"{path}: data after the end of the zlib stream")
    return parts[0] if len(parts) == 1 else b"".join(parts)


def _unpack(rows: np.ndarray, width: int, height: int, samples: int, depth: int) -> np.ndarray:
    """Raw scanlines (height, row_bytes) -> samples (height, width, samples), uint8 or uint16."""
    if depth == 8:
        return rows.reshape(height, width, samples)
    if depth == 16:
        return rows.view(">u2").astype(np.uint16).reshape(height, width, samples)
    # Below 8 bits there is one sample per pixel, packed from the most significant bit.
    shifts = np.arange(8 - depth, -1, -depth, dtype=np.uint8)
    vals = (rows[:, :, None] >> shifts) & np.uint8((1 << depth) - 1)
    return vals.reshape(height, -1)[:, :width].reshape(height, width, 1)


def _to_float(path: str, img: np.ndarray, ct: int, depth: int, palette, trns) -> np.ndarray:
    if ct == 3:
        idx = img[..., 0]
        n = len(palette)
        if int(idx.max()) >= n:
            raise ValueError(f"{path}: palette index {int(idx.max())} out of range (the palette "
                             f"has {n} entries)")
        table = palette
        if trns is not None:
            alpha = np.full((n, 1), 255, np.uint8)
            alpha[:len(trns), 0] = trns
            table = np.concatenate([palette, alpha], axis=1)
        return np.divide(table[idx], 255, dtype=np.float32)
    maxval = (1 << depth) - 1
    out = np.divide(img, maxval, dtype=np.float32)
    if trns is not None:  # grey or RGB with a transparent colour
        if np.any(trns > maxval):  # a key outside the sample range matches nothing
            opaque = np.ones(img.shape[:2], bool)
        else:
            opaque = np.any(img != trns.astype(img.dtype), axis=2)
        out = np.concatenate([out, opaque[..., None].astype(np.float32)], axis=2)
    return out


def _unfilter_numpy(data, width: int, height: int, bits_per_pixel: int) -> np.ndarray:
    """The numpy twin of the compiled png_unfilter: (height, row_bytes) raw scanlines."""
    rb = _row_bytes(width, bits_per_pixel)
    bpp = max(1, bits_per_pixel // 8)
    a = np.frombuffer(data, np.uint8)
    if a.size != height * (rb + 1):
        raise ValueError(f"png_unfilter: expected {height * (rb + 1)} bytes (height x "
                         f"(1 + row_bytes) = {height} x (1 + {rb})), got {a.size}")
    a = a.reshape(height, rb + 1)
    types = a[:, 0]
    bad = np.flatnonzero(types > 4)
    if bad.size:
        y = int(bad[0])
        raise ValueError(f"png_unfilter: row {y} has filter type {types[y]} (must be 0..4)")
    out = a[:, 1:].copy()
    # None and Sub rows do not depend on other rows: all at once.
    sub = np.flatnonzero(types == 1)
    if sub.size:
        out[sub] = np.cumsum(out[sub].reshape(sub.size, rb // bpp, bpp), axis=1,
                             dtype=np.uint8).reshape(sub.size, rb)
    # Up, Average and Paeth rows depend on the row above: in order, a run of Up rows at once.
    dep = np.flatnonzero(types >= 2)
    zero = np.zeros(rb, np.uint8)
    i = 0
    while i < dep.size:
        y = int(dep[i])
        prev = out[y - 1] if y else zero
        if types[y] == 2:
            j = i
            while j + 1 < dep.size and dep[j + 1] == dep[j] + 1 and types[dep[j + 1]] == 2:
                j += 1
            e = int(dep[j]) + 1
            out[y:e] = np.cumsum(out[y:e], axis=0, dtype=np.uint8) + prev
            i = j + 1
            continue
        cur, up = out[y].tolist(), prev.tolist()
        if types[y] == 3:
            for k in range(rb):
                left = cur[k - bpp] if k >= bpp else 0
                cur[k] = (cur[k] + ((left + up[k]) >> 1)) & 255
        else:
            for k in range(rb):
                if k >= bpp:
                    left, ul = cur[k - bpp], up[k - bpp]
                    b = up[k]
                    pa, pb, pc = abs(b - ul), abs(left - ul), abs(left + b - 2 * ul)
                    pred = left if pa <= pb and pa <= pc else (b if pb <= pc else ul)
                else:
                    pred = up[k]
                cur[k] = (cur[k] + pred) & 255
        out[y] = cur
        i += 1
    return out


def _filter_numpy(rows: np.ndarray, bytes_per_pixel: int, filter_type: int = 2,
                  first_row_filter: int = 1) -> bytes:
    """The numpy twin of the compiled png_filter: row 0 filtered with `first_row_filter`, the
    others with `filter_type`."""
    h, rb = rows.shape
    out = np.empty((h, rb + 1), np.uint8)
    x = rows.astype(np.int16)
    for sel, ftype in ((slice(1, None), filter_type), (slice(0, 1), first_row_filter)):
        b = np.zeros_like(x)
        b[1:] = x[:-1]
        xs, b = x[sel], b[sel]
        if not len(xs):
            continue
        a = np.zeros_like(xs)
        a[:, bytes_per_pixel:] = xs[:, :-bytes_per_pixel]
        if ftype == 0:
            pred = 0
        elif ftype == 1:
            pred = a
        elif ftype == 2:
            pred = b
        elif ftype == 3:
            pred = (a + b) >> 1
        elif ftype == 4:
            c = np.zeros_like(xs)
            c[:, bytes_per_pixel:] = b[:, :-bytes_per_pixel]
            pa, pb, pc = np.abs(b - c), np.abs(a - c), np.abs(a + b - 2 * c)
            pred = np.where((pa <= pb) & (pa <= pc), a, np.where(pb <= pc, b, c))
        else:
            raise ValueError(f"png_filter: filter types must be 0..4, got {ftype}")
        out[sel, 0] = ftype
        out[sel, 1:] = (xs - pred) & 0xFF
    return out.tobytes()


def _chunk(ctype: bytes, body: bytes) -> bytes:
    crc = zlib.crc32(body, zlib.crc32(ctype))
    return struct.pack(">I", len(body)) + ctype + body + struct.pack(">I", crc)


def encode_png(image: np.ndarray, level: int = 1, native=None) -> bytes:
    """The bytes of an 8-bit PNG file of a float image (see write_png). Raises ValueError for an
    image of the wrong shape or type."""
    a = np.asarray(image)
    if a.ndim == 2:
        a = a[:, :, None]
    if a.ndim != 3 or not 1 <= a.shape[2] <= 4:
        raise ValueError(f"image must be H by W or H by W by C with C in 1..4, got shape "
                         f"{np.shape(image)}")
    h, w, c = a.shape
    if h == 0 or w == 0 or h * w > MAX_PIXELS:
        raise ValueError(f"image is {w}x{h} pixels; it must be non-empty and at most "
                         f"{MAX_PIXELS} pixels")
    if not np.issubdtype(a.dtype, np.floating):
        raise ValueError(f"image must be a float array (values 0..1), got {a.dtype}")
    if (isinstance(level, bool) or not isinstance(level, (int, np.integer))
            or not -1 <= level <= 9):
        raise ValueError(f"zlib level must be an integer in -1..9, got {level!r}")
    q = np.empty(a.shape, np.float32)
    np.fmax(a, 0.0, out=q)  # fmax/fmin return the number where the other operand is NaN
    np.fmin(q, 1.0, out=q)
    q *= 255.0
    rows = np.rint(q, out=q).astype(np.uint8).reshape(h, w * c)
    if native is not None:
        filtered = native.png_filter(rows, c, _WRITE_FILTER, _WRITE_FIRST_ROW_FILTER)
    else:
        filtered = _filter_numpy(rows, c, _WRITE_FILTER, _WRITE_FIRST_ROW_FILTER)
    data = zlib.compress(filtered, int(level))
    colour_type = {1: 0, 2: 4, 3: 2, 4: 6}[c]
    parts = [SIGNATURE, _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, colour_type, 0, 0, 0))]
    view = memoryview(data)
    for start in range(0, len(data), _IDAT_CHUNK):
        parts.append(_chunk(b"IDAT", bytes(view[start:start + _IDAT_CHUNK])))
    parts.append(_chunk(b"IEND", b""))
    return b"".join(parts)


def _new_file_mode(path: str) -> int:
    """The permission bits a plain open(path, "w") would give: the existing file's, else
    0o666 without the umask."""
    try:
        return os.stat(path).st_mode & 0o7777
    except OSError:
        pass
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return 0o666 & ~int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    return 0o644


def write_png(path: os.PathLike | str, image: np.ndarray, level: int = 1, native=None) -> None:
    """Write a float image H by W or H by W by C (C 1 grey, 2 grey+alpha, 3 RGB, 4 RGBA) as an
    8-bit PNG: values clamped to 0..1 (NaN as 0) and rounded to the nearest of 0..255.

    Rows are filtered Sub (the first) and Up (by ``native``'s png_filter if given, else numpy)
    and compressed at zlib ``level`` (1, the default, is fast). Written atomically: to a
    uniquely named temporary file in the same folder, then renamed over ``path`` (over its
    target if it is a symbolic link) with the permissions a new or the existing file would have;
    on any failure the temporary file is removed and ``path`` is untouched. Raises ValueError
    naming the path for a bad image, OSError for a file that cannot be written.
    """
    path = os.fspath(path)
    try:
        data = encode_png(image, level, native)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    target = os.path.realpath(path)  # a symbolic link's target is replaced, not the link
    folder, name = os.path.split(target)
    fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, _new_file_mode(target))  # mkstemp creates the file private (0600)
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
