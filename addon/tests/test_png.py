"""PNG reading and writing without OpenImageIO (facesketch.core.png).

References: Debian's ImageMagick (/usr/bin/convert, required: its absence fails the tests) writes
and decodes files of every colour type and bit depth; hand-filtered streams (all five filter
types, filtered here straight from the PNG specification) check the numpy fallback and the
compiled png_unfilter. The native tests need facesketch._core with png_unfilter/png_filter and
fail, not skip, without it.
"""

import os
import struct
import subprocess
import time
import tracemalloc
import zlib

import numpy as np
import pytest

from facesketch.core import png

CONVERT = "/usr/bin/convert"


# --- helpers ------------------------------------------------------------------------------------

def chunk(ctype: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + ctype + body + struct.pack(">I", zlib.crc32(ctype + body))


def ihdr(w, h, depth, ctype, interlace=0):
    return chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, depth, ctype, 0, 0, interlace))


def png_file(w, h, depth, ctype, stream: bytes, extra=(), interlace=0, compress=True) -> bytes:
    """A PNG file of a filtered (uncompressed unless compress=False) IDAT stream; `extra` chunks
    go between IHDR and IDAT."""
    data = zlib.compress(stream) if compress else stream
    return (png.SIGNATURE + ihdr(w, h, depth, ctype, interlace) + b"".join(extra)
            + chunk(b"IDAT", data) + chunk(b"IEND", b""))


def paeth(a, b, c):
    p = a + b - c
    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
    if pa <= pb and pa <= pc:
        return a
    return b if pb <= pc else c


def spec_filter(rows, types, bpp):
    """Filter raw rows (list of bytes) with per-row filter types, byte by byte as the PNG
    specification (section 9) defines the filters."""
    out = bytearray()
    prev = bytes(len(rows[0]))
    for row, t in zip(rows, types):
        out.append(t)
        for i, x in enumerate(row):
            a = row[i - bpp] if i >= bpp else 0
            b = prev[i]
            c = prev[i - bpp] if i >= bpp else 0
            pred = (0, a, b, (a + b) // 2, paeth(a, b, c))[t]
            out.append((x - pred) % 256)
        prev = row
    return bytes(out)


def pack_rows(samples: np.ndarray, depth: int):
    """Samples (H, W, C) -> raw scanlines (list of bytes) of a bit depth."""
    h, w, c = samples.shape
    if depth == 16:
        return [samples[y].astype(">u2").tobytes() for y in range(h)]
    if depth == 8:
        return [samples[y].astype(np.uint8).tobytes() for y in range(h)]
    rows = []
    for y in range(h):
        bits = "".join(format(int(v), f"0{depth}b") for v in samples[y].ravel())
        bits += "0" * (-len(bits) % 8)
        rows.append(bytes(int(bits[i:i + 8], 2) for i in range(0, len(bits), 8)))
    return rows


def im_rgba(path) -> np.ndarray:
    """ImageMagick's decode of a file as float32 RGBA (H, W, 4), 0..1."""
    w, h, _ = png.read_png_size(path)
    out = subprocess.run([CONVERT, str(path), "-depth", "16", "-endian", "MSB", "rgba:-"],
                         check=True, capture_output=True).stdout
    return np.divide(np.frombuffer(out, ">u2").reshape(h, w, 4), 65535, dtype=np.float32)


def as_rgba(img: np.ndarray) -> np.ndarray:
    c = img.shape[2]
    grey = img[..., :1] if c <= 2 else None
    rgb = np.repeat(grey, 3, axis=2) if grey is not None else img[..., :3]
    alpha = img[..., -1:] if c in (2, 4) else np.ones_like(img[..., :1])
    return np.concatenate([rgb, alpha], axis=2)


def header(path):
    b = open(path, "rb").read(29)
    w, h, depth, ctype, _, _, interlace = struct.unpack(">IIBBBBB", b[16:29])
    return depth, ctype, interlace


def chunk_types(data: bytes):
    pos, out = 8, []
    while pos < len(data):
        length, t = struct.unpack(">I4s", data[pos:pos + 8])
        out.append(t)
        pos += 12 + length
    return out


def check_error(exc_info, path, *words):
    msg = str(exc_info.value)
    assert msg.startswith(f"{path}: "), msg
    assert "\n" not in msg, msg
    for w in words:
        assert w in msg, msg


# --- fixtures -----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def fs():
    from facesketch.core import native

    try:
        mod = native.load()
    except native.NativeModuleMissing as exc:
        pytest.fail(f"the native PNG tests need the compiled module: {exc}")
    for name in ("png_unfilter", "png_filter"):
        if not hasattr(mod, name):
            pytest.fail(f"{getattr(mod, '__file__', mod)} has no {name}: it predates the PNG "
                        "codec, rebuild it (./setup.sh)")
    return mod


@pytest.fixture(params=["numpy", "native"])
def impl(request):
    """The `native` argument of read_png/write_png: None (numpy) or the compiled module."""
    return request.getfixturevalue("fs") if request.param == "native" else None


@pytest.fixture(scope="module")
def convert():
    if not os.access(CONVERT, os.X_OK):
        pytest.fail(f"{CONVERT} (Debian's ImageMagick) is needed as the reference PNG codec: "
                    "apt-get install imagemagick")
    return CONVERT


# --- against ImageMagick ------------------------------------------------------------------------

RNG_SEED = 20240611
W, H = 29, 19  # odd sizes: partial bytes at low bit depths, every Adam7 pass partly filled


def _source(kind):
    """Raw ImageMagick input (format, depth, bytes) and the exact samples it holds (or None when
    ImageMagick changes them, as quantising to a palette does)."""
    rng = np.random.default_rng(RNG_SEED)
    if kind.startswith("grey"):
        depth = int(kind[4:])
        levels = rng.integers(0, 2**depth, (H, W, 1))
        if depth == 16:
            return "gray", 16, levels.astype(">u2").tobytes(), levels / 65535
        v8 = (levels * (255 // (2**depth - 1))).astype(np.uint8)
        return "gray", 8, v8.tobytes(), levels / (2**depth - 1)
    c = {"rgb": 3, "rgba": 4}[kind.rstrip("0123456789")]
    depth = int(kind.lstrip("rgba"))
    v = rng.integers(0, 2**depth, (H, W, c))
    data = v.astype(">u2" if depth == 16 else np.uint8).tobytes()
    return kind.rstrip("0123456789"), depth, data, v / (2**depth - 1)


def _binary_alpha_rgba(tmp_path, grey: bool):
    """An 8-bit RGBA raw file whose transparent pixels are all black (ImageMagick then writes a
    tRNS chunk instead of an alpha channel)."""
    rng = np.random.default_rng(RNG_SEED + 1)
    v = rng.integers(1, 256, (H, W, 3)).astype(np.uint8)
    if grey:
        v[..., 1] = v[..., 2] = v[..., 0]
    t = rng.random((H, W)) < 0.3
    v[t] = 0
    a = np.where(t, 0, 255).astype(np.uint8)[..., None]
    f = tmp_path / "src.rgba"
    f.write_bytes(np.concatenate([v, a], axis=2).tobytes())
    return f


# (name, source, extra convert arguments, expected (bit depth, colour type), tRNS expected)
IM_CASES = [
    ("grey1", "grey1", ["-define", "png:bit-depth=1", "-define", "png:color-type=0"], (1, 0)),
    ("grey2", "grey2", ["-define", "png:bit-depth=2", "-define", "png:color-type=0"], (2, 0)),
    ("grey4", "grey4", ["-define", "png:bit-depth=4", "-define", "png:color-type=0"], (4, 0)),
    ("grey8", "grey8", ["-define", "png:bit-depth=8", "-define", "png:color-type=0"], (8, 0)),
    ("grey16", "grey16", ["-define", "png:bit-depth=16", "-define", "png:color-type=0"], (16, 0)),
    ("rgb8", "rgb8", ["-define", "png:bit-depth=8", "-define", "png:color-type=2"], (8, 2)),
    ("rgb16", "rgb16", ["-define", "png:bit-depth=16", "-define", "png:color-type=2"], (16, 2)),
    ("rgba8", "rgba8", ["-define", "png:bit-depth=8", "-define", "png:color-type=6"], (8, 6)),
    ("rgba16", "rgba16", ["-define", "png:bit-depth=16", "-define", "png:color-type=6"], (16, 6)),
    ("ga8", "rgba8", ["-colorspace", "Gray", "-define", "png:bit-depth=8", "-define",
                      "png:color-type=4"], (8, 4)),
    ("ga16", "rgba16", ["-colorspace", "Gray", "-define", "png:bit-depth=16", "-define",
                        "png:color-type=4"], (16, 4)),
    ("palette2", "rgb8", ["-colors", "3", "-define", "png:bit-depth=2", "-define",
                          "png:color-type=3"], (2, 3)),
    ("palette4", "rgb8", ["-colors", "12", "-define", "png:bit-depth=4", "-define",
                          "png:color-type=3"], (4, 3)),
    ("palette8", "rgb8", ["-colors", "200", "PNG8:"], (8, 3)),
    ("palette8_trns", "binary_alpha", ["-colors", "50", "PNG8:"], (8, 3)),
    ("grey8_trns", "binary_alpha_grey", ["-colorspace", "Gray", "-define", "png:color-type=0"],
     (8, 0)),
    ("rgb8_trns", "binary_alpha", ["-define", "png:color-type=2"], (8, 2)),
]


@pytest.mark.parametrize("interlace", [False, True], ids=["plain", "adam7"])
@pytest.mark.parametrize("name,source,args,expected", IM_CASES, ids=[c[0] for c in IM_CASES])
def test_decodes_imagemagick_files(tmp_path, convert, impl, name, source, args, expected,
                                   interlace):
    if source.startswith("binary_alpha"):
        src = _binary_alpha_rgba(tmp_path, source.endswith("grey"))
        fmt, depth, exact = "rgba", 8, None
    else:
        fmt, depth, data, exact = _source(source)
        src = tmp_path / f"src.{fmt}"
        src.write_bytes(data)
        if source.startswith("rgba") and "Gray" in args or name.startswith("palette"):
            exact = None  # ImageMagick changes the pixels
    out = tmp_path / f"{name}.png"
    prefix = "PNG8:" if "PNG8:" in args else ""
    opts = [a for a in args if a != "PNG8:"] + (["-interlace", "PNG"] if interlace else [])
    subprocess.run([convert, "-size", f"{W}x{H}", "-depth", str(depth), "-endian", "MSB",
                    f"{fmt}:{src}", *opts, f"{prefix}{out}"], check=True, capture_output=True)
    assert header(out) == (*expected, int(interlace)), "ImageMagick wrote another format"
    has_trns = b"tRNS" in chunk_types(out.read_bytes())
    assert has_trns == name.endswith("trns")

    img = png.read_png(out, native=impl)
    assert img.dtype == np.float32 and img.ndim == 3 and img.shape[:2] == (H, W)
    channels = {0: 1, 2: 3, 3: 3, 4: 2, 6: 4}[expected[1]] + has_trns
    assert img.shape[2] == channels
    assert png.read_png_size(out) == (W, H, channels)
    np.testing.assert_array_equal(as_rgba(img), im_rgba(out))
    if exact is not None:
        np.testing.assert_array_equal(img, exact.astype(np.float32))


def test_imagemagick_reads_what_write_png_writes(tmp_path, convert, impl):
    rng = np.random.default_rng(3)
    for c in (1, 2, 3, 4):
        img = rng.random((H, W, c)).astype(np.float32)
        path = tmp_path / f"w{c}.png"
        png.write_png(path, img, native=impl)
        assert header(path) == (8, {1: 0, 2: 4, 3: 2, 4: 6}[c], 0)
        expected = np.rint(img * 255) / np.float32(255)
        np.testing.assert_array_equal(im_rgba(path), as_rgba(expected.astype(np.float32)))
        check = subprocess.run([convert, str(path), "-format", "%wx%h", "info:"], check=True,
                               capture_output=True, text=True)
        assert check.stdout == f"{W}x{H}" and not check.stderr


# --- hand-filtered streams: every filter type, bit depth and colour type ------------------------

# (colour type, bit depth)
ALL_FORMATS = [(0, 1), (0, 2), (0, 4), (0, 8), (0, 16), (2, 8), (2, 16), (3, 1), (3, 2), (3, 4),
               (3, 8), (4, 8), (4, 16), (6, 8), (6, 16)]


def _crafted(ctype, depth, types, w=W, seed=0):
    """Random samples, the file of them filtered with `types` per row, and the expected image."""
    rng = np.random.default_rng(seed)
    h = len(types)
    spp = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}[ctype]
    maxval = 2**depth - 1
    extra = []
    if ctype == 3:
        n = min(2**depth, 200)
        pal = rng.integers(0, 256, (n, 3)).astype(np.uint8)
        samples = rng.integers(0, n, (h, w, 1))
        extra = [chunk(b"PLTE", pal.tobytes())]
        expected = pal[samples[..., 0]] / 255
    else:
        samples = rng.integers(0, maxval + 1, (h, w, spp))
        expected = samples / maxval
    rows = pack_rows(samples, depth)
    bpp = max(1, spp * depth // 8)
    stream = spec_filter(rows, types, bpp)
    return png_file(w, h, depth, ctype, stream, extra), rows, stream, expected.astype(np.float32)


@pytest.mark.parametrize("ctype,depth", ALL_FORMATS, ids=[f"ct{c}_{d}bit" for c, d in ALL_FORMATS])
def test_all_five_filters_decode(tmp_path, impl, ctype, depth):
    types = [0, 1, 2, 3, 4, 4, 3, 2, 1, 0, 2, 2, 2, 4, 1, 3, 3, 2, 0, 4]
    data, rows, stream, expected = _crafted(ctype, depth, types, seed=ctype * 100 + depth)
    path = tmp_path / "f.png"
    path.write_bytes(data)
    np.testing.assert_array_equal(png.read_png(path, native=impl), expected)


@pytest.mark.parametrize("bpp_bits", [1, 2, 4, 8, 16, 24, 32, 48, 64])
@pytest.mark.parametrize("first", [0, 1, 2, 3, 4])
def test_unfilter_numpy_and_native_agree_with_the_spec(fs, bpp_bits, first):
    rng = np.random.default_rng(bpp_bits * 10 + first)
    w, h = 23, 40
    rb = (w * bpp_bits + 7) // 8
    raw = rng.integers(0, 256, (h, rb)).astype(np.uint8)
    types = [first] + list(rng.integers(0, 5, h - 1))
    stream = spec_filter([bytes(r) for r in raw], types, max(1, bpp_bits // 8))
    np.testing.assert_array_equal(png._unfilter_numpy(stream, w, h, bpp_bits), raw)
    spp, depth = {1: (1, 1), 2: (1, 2), 4: (1, 4), 8: (1, 8), 16: (1, 16), 24: (3, 8),
                  32: (4, 8), 48: (3, 16), 64: (4, 16)}[bpp_bits]
    out = fs.png_unfilter(stream, w, h, spp, depth)
    assert out.dtype == np.uint8 and out.shape == (h, rb)
    np.testing.assert_array_equal(out, raw)
    # bytes-like objects other than bytes are accepted too
    np.testing.assert_array_equal(fs.png_unfilter(memoryview(stream), w, h, spp, depth), raw)
    np.testing.assert_array_equal(fs.png_unfilter(bytearray(stream), w, h, spp, depth), raw)


@pytest.mark.parametrize("bpp", range(1, 9))
def test_native_filter_matches_numpy_and_round_trips(fs, bpp):
    rng = np.random.default_rng(bpp)
    raw = rng.integers(0, 256, (17, bpp * 13)).astype(np.uint8)
    raw[5:9] = raw[4]  # some repeated rows
    for ftype in range(5):
        for first in range(5):
            a = fs.png_filter(raw, bpp, ftype, first)
            assert isinstance(a, bytes)
            assert a == png._filter_numpy(raw, bpp, ftype, first)
            assert a == spec_filter([bytes(r) for r in raw], [first] + [ftype] * 16, bpp)
            bits = 8 * bpp
            spp, depth = (bpp, 8) if bpp <= 4 else (bpp // 2, 16)
            if bpp in (5, 7):  # no PNG format has 5 or 7 bytes per pixel: numpy only
                np.testing.assert_array_equal(png._unfilter_numpy(a, 13, 17, bits), raw)
                continue
            np.testing.assert_array_equal(fs.png_unfilter(a, raw.shape[1] // bpp, 17, spp,
                                                          depth), raw)
    assert fs.png_filter(raw, bpp) == fs.png_filter(raw, bpp, 2, 1)  # default: Sub, then Up


def test_native_validation(fs):
    stream = spec_filter([bytes(6)] * 3, [0, 1, 2], 3)
    assert fs.png_unfilter(stream, 2, 3, 3, 8).shape == (3, 6)
    with pytest.raises(ValueError, match=r"expected 21 bytes .* got 20"):
        fs.png_unfilter(stream[:-1], 2, 3, 3, 8)
    with pytest.raises(ValueError, match=r"expected 21 bytes .* got 22"):
        fs.png_unfilter(stream + b"\0", 2, 3, 3, 8)
    bad = bytearray(stream)
    bad[14] = 5
    with pytest.raises(ValueError, match=r"row 2 has filter type 5"):
        fs.png_unfilter(bytes(bad), 2, 3, 3, 8)
    for args in [(0, 3, 3, 8), (2, 0, 3, 8), (-1, 3, 3, 8), (2, 3, 5, 8), (2, 3, 3, 3),
                 (2, 3, 3, 4), (2**15, 2**14 + 1, 1, 8)]:
        with pytest.raises(ValueError):
            fs.png_unfilter(stream, *args)
    with pytest.raises(ValueError):
        fs.png_filter(np.zeros((3, 6), np.uint8), 0)
    with pytest.raises(ValueError):
        fs.png_filter(np.zeros((3, 6), np.uint8), 3, 5)
    with pytest.raises(ValueError):
        fs.png_filter(np.zeros((0, 6), np.uint8), 3)
    with pytest.raises(ValueError):
        fs.png_filter(np.zeros((3, 6, 1), np.uint8), 3)
    with pytest.raises(TypeError):
        fs.png_filter(np.zeros((3, 6), np.float32), 3)


# --- write -> read --------------------------------------------------------------------------------

@pytest.mark.parametrize("shape", [(1, 1), (7, 5), (40, 33, 1), (40, 33, 2), (40, 33, 3),
                                   (40, 33, 4), (3, 300, 3)])
def test_write_read_is_8bit_rounding(tmp_path, impl, fs, shape):
    rng = np.random.default_rng(len(shape) * 100 + shape[-1])
    img = rng.uniform(-0.2, 1.2, shape).astype(np.float32)
    img.flat[0] = np.nan
    path = tmp_path / "rt.png"
    png.write_png(path, img, native=impl)
    back = png.read_png(path, native=impl)
    q = np.rint(np.clip(np.nan_to_num(img, nan=0.0), 0, 1) * np.float32(255))
    expected = (q / np.float32(255)).astype(np.float32).reshape(shape[0], shape[1], -1)
    np.testing.assert_array_equal(back, expected)
    # both implementations write and read the same bytes
    other = fs if impl is None else None
    path2 = tmp_path / "rt2.png"
    png.write_png(path2, img, native=other)
    assert path2.read_bytes() == path.read_bytes()
    np.testing.assert_array_equal(png.read_png(path, native=other), back)
    # written again, the decoded image gives the same file (8-bit values are fixed points)
    png.write_png(path2, back, native=impl)
    assert path2.read_bytes() == path.read_bytes()
    assert sorted(os.listdir(tmp_path)) == ["rt.png", "rt2.png"]


def test_write_levels_and_filter_helps(tmp_path, fs):
    y, x = np.mgrid[0:128, 0:128] / 128.0
    rng = np.random.default_rng(0)
    img = np.stack([0.6 + 0.2 * x, 0.45 + 0.1 * y, 0.4 + 0.05 * x * y], -1)
    img = (img + rng.normal(0, 0.01, img.shape)).astype(np.float32)
    sizes = {}
    for level in (0, 1, 9):
        png.write_png(tmp_path / f"l{level}.png", img, level=level, native=fs)
        sizes[level] = (tmp_path / f"l{level}.png").stat().st_size
        np.testing.assert_array_equal(png.read_png(tmp_path / f"l{level}.png", native=fs),
                                      png.read_png(tmp_path / "l0.png"))
    assert sizes[9] <= sizes[1] < sizes[0]
    rows = np.rint(img * 255).astype(np.uint8).reshape(128, -1)
    unfiltered = len(zlib.compress(fs.png_filter(rows, 3, 0, 0), 1))
    assert len(zlib.compress(fs.png_filter(rows, 3), 1)) < 0.9 * unfiltered
    with pytest.raises(ValueError, match="zlib level"):
        png.write_png(tmp_path / "bad.png", img, level=10)


def test_write_refuses_bad_images(tmp_path):
    path = tmp_path / "bad.png"
    for img in [np.zeros((4, 4, 5), np.float32), np.zeros((4,), np.float32),
                np.zeros((0, 4, 3), np.float32), np.zeros((4, 4, 3), np.uint8),
                np.zeros((2, 2, 2, 2), np.float32)]:
        with pytest.raises(ValueError) as e:
            png.write_png(path, img)
        check_error(e, str(path))
    assert os.listdir(tmp_path) == []


# --- atomic write ---------------------------------------------------------------------------------

@pytest.mark.parametrize("error", [OSError("disk full"), KeyboardInterrupt()])
def test_failed_write_leaves_nothing(tmp_path, monkeypatch, error):
    img = np.full((8, 8, 3), 0.5, np.float32)

    def fail(*args, **kwargs):
        raise error

    monkeypatch.setattr(png.os, "replace", fail)
    with pytest.raises(type(error)):
        png.write_png(tmp_path / "a.png", img)
    assert os.listdir(tmp_path) == []

    # an existing file is left as it was
    monkeypatch.undo()
    png.write_png(tmp_path / "a.png", img)
    before = (tmp_path / "a.png").read_bytes()
    monkeypatch.setattr(png.os, "replace", fail)
    with pytest.raises(type(error)):
        png.write_png(tmp_path / "a.png", np.zeros((3, 3), np.float32))
    assert os.listdir(tmp_path) == ["a.png"]
    assert (tmp_path / "a.png").read_bytes() == before


def test_failed_write_during_writing_leaves_nothing(tmp_path, monkeypatch):
    real_fdopen = os.fdopen

    class Failing:
        def __init__(self, f):
            self.f = f

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.f.close()

        def write(self, data):
            self.f.write(data[:10])
            raise OSError("no space left on device")

    monkeypatch.setattr(png.os, "fdopen", lambda fd, mode: Failing(real_fdopen(fd, mode)))
    with pytest.raises(OSError, match="no space"):
        png.write_png(tmp_path / "a.png", np.zeros((4, 4), np.float32))
    assert os.listdir(tmp_path) == []


def test_write_into_a_missing_folder_fails_cleanly(tmp_path):
    with pytest.raises(OSError):
        png.write_png(tmp_path / "missing" / "a.png", np.zeros((4, 4), np.float32))
    assert os.listdir(tmp_path) == []


def test_write_through_a_symbolic_link_replaces_its_target(tmp_path):
    (tmp_path / "real").mkdir()
    target = tmp_path / "real" / "a.png"
    png.write_png(target, np.zeros((4, 4), np.float32))
    (tmp_path / "link.png").symlink_to(target)
    png.write_png(tmp_path / "link.png", np.ones((4, 4), np.float32))
    assert (tmp_path / "link.png").is_symlink()
    assert png.read_png(target).min() == 1.0
    assert sorted(os.listdir(tmp_path / "real")) == ["a.png"]


def test_written_file_has_ordinary_permissions(tmp_path):
    umask = os.umask(0o022)
    os.umask(umask)
    png.write_png(tmp_path / "a.png", np.zeros((4, 4), np.float32))
    assert (tmp_path / "a.png").stat().st_mode & 0o777 == 0o666 & ~umask
    os.chmod(tmp_path / "a.png", 0o600)
    png.write_png(tmp_path / "a.png", np.ones((4, 4), np.float32))
    assert (tmp_path / "a.png").stat().st_mode & 0o777 == 0o600


# --- invalid files --------------------------------------------------------------------------------

@pytest.fixture
def good(tmp_path):
    img = np.random.default_rng(5).random((30, 20, 3)).astype(np.float32)
    path = tmp_path / "good.png"
    png.write_png(path, img)
    return path.read_bytes()


def _write(tmp_path, data, name="bad.png"):
    path = tmp_path / name
    path.write_bytes(data)
    return path


@pytest.mark.parametrize("cut", [5, 8, 20, 40, -30, -12, -1])
def test_truncated_file(tmp_path, impl, good, cut):
    path = _write(tmp_path, good[:cut])
    with pytest.raises(ValueError) as e:
        png.read_png(path, native=impl)
    check_error(e, str(path))
    assert "truncated" in str(e.value) or "signature" in str(e.value)


def test_bad_crc(tmp_path, impl, good):
    for where, name in [(20, "IHDR"), (45, "IDAT"), (len(good) - 20, "IDAT")]:
        data = bytearray(good)
        data[where] ^= 0x01
        path = _write(tmp_path, bytes(data))
        with pytest.raises(ValueError) as e:
            png.read_png(path, native=impl)
        check_error(e, str(path), "CRC mismatch", name)


def test_bad_signature(tmp_path, impl, good):
    for data in [b"\x88" + good[1:], b"GIF89a" + good[6:], b"", b"hello"]:
        path = _write(tmp_path, data)
        assert not png.is_png(path)
        with pytest.raises(ValueError) as e:
            png.read_png(path, native=impl)
        check_error(e, str(path), "signature")
        with pytest.raises(ValueError):
            png.read_png_size(path)
    assert png.is_png(_write(tmp_path, good, "ok.png"))
    assert not png.is_png(tmp_path / "missing.png")


@pytest.mark.parametrize("w,h", [(100_000, 100_000), (16385, 16384), (2**31 - 1, 2**31 - 1)])
def test_huge_dimensions_refused_before_decompression(tmp_path, impl, w, h):
    # IDAT of a "real" stream: if it were inflated with the claimed size in mind, it would be
    # enormous; the header check must come first.
    bomb = zlib.compress(b"\0" * (8 << 20), 9)
    path = _write(tmp_path, png.SIGNATURE + ihdr(w, h, 8, 6) + chunk(b"IDAT", bomb)
                  + chunk(b"IEND", b""))
    tracemalloc.start()
    t = time.perf_counter()
    try:
        with pytest.raises(ValueError) as e:
            png.read_png(path, native=impl)
        elapsed = time.perf_counter() - t
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    check_error(e, str(path), f"{w}x{h}", str(png.MAX_PIXELS))
    assert elapsed < 0.5
    assert peak < 256 * 1024, f"{peak} bytes allocated to refuse a header"
    assert png.read_png_size(path)[:2] == (w, h)  # the size alone is still reported


def test_max_pixels_is_accepted_but_short_data_refused(tmp_path, impl):
    # 16384 x 16384 is allowed; a tiny IDAT must be refused without allocating the image.
    path = _write(tmp_path, png.SIGNATURE + ihdr(16384, 16384, 8, 0)
                  + chunk(b"IDAT", zlib.compress(b"\0" * 1000)) + chunk(b"IEND", b""))
    tracemalloc.start()
    try:
        with pytest.raises(ValueError) as e:
            png.read_png(path, native=impl)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    check_error(e, str(path), "1000 bytes", str(16384 * 16385))
    assert peak < 256 * 1024


def test_decompression_bomb_refused(tmp_path, impl):
    w, h = 64, 64
    expected = h * (1 + 3 * w)
    bomb = zlib.compress(b"\0" * (64 << 20), 9)  # 64 MiB from about 64 KiB
    for split in (False, True):  # one IDAT, or many
        if split:
            idat = b"".join(chunk(b"IDAT", bomb[i:i + 4096]) for i in range(0, len(bomb), 4096))
        else:
            idat = chunk(b"IDAT", bomb)
        path = _write(tmp_path, png.SIGNATURE + ihdr(w, h, 8, 2) + idat + chunk(b"IEND", b""))
        tracemalloc.start()
        try:
            with pytest.raises(ValueError) as e:
                png.read_png(path, native=impl)
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        check_error(e, str(path), "beyond", str(expected))
        assert peak < 4 * len(bomb) + 64 * 1024, f"{peak} bytes allocated for a bomb"


def _simple(w=4, h=3, depth=8, ctype=2, types=None):
    spp = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}[ctype]
    rows = [bytes((x * 7 + y * 3) % 256 for x in range((w * spp * depth + 7) // 8))
            for y in range(h)]
    return spec_filter(rows, types or [0] * h, max(1, spp * depth // 8))


def test_invalid_structure(tmp_path, impl):
    s = _simple()
    end = chunk(b"IEND", b"")
    pal = chunk(b"PLTE", bytes(range(6)))
    cases = {
        "bit depth 4 is invalid for colour type 2": png_file(4, 3, 4, 2, s),
        "bit depth 16 is invalid for colour type 3": png_file(4, 3, 16, 3, s),
        "invalid colour type 5": png_file(4, 3, 8, 5, s),
        "invalid image size 0x3": png_file(0, 3, 8, 2, s),
        "unknown interlace method 2": png_file(4, 3, 8, 2, s, interlace=2),
        "row 1 has filter type 7": png_file(4, 3, 8, 2, s[:13] + b"\x07" + s[14:]),
        "image data has 38 bytes, expected 39": png_file(4, 3, 8, 2, s[:-1]),
        "inflates beyond the expected 39": png_file(4, 3, 8, 2, s + b"\0"),
        "corrupt image data": png_file(4, 3, 8, 2, b"not zlib at all", compress=False),
        "incomplete": png_file(4, 3, 8, 2, zlib.compress(s)[:-3], compress=False),
        "after the end of the zlib stream": png_file(4, 3, 8, 2, zlib.compress(s) + b"xx",
                                                     compress=False),
        "no image data": png.SIGNATURE + ihdr(4, 3, 8, 2) + end,
        "not consecutive": png.SIGNATURE + ihdr(4, 3, 8, 2) + chunk(b"IDAT", zlib.compress(s)[:5])
        + chunk(b"tEXt", b"a\0b") + chunk(b"IDAT", zlib.compress(s)[5:]) + end,
        "palette image without a PLTE chunk": png_file(4, 3, 8, 3, _simple(ctype=3)),
        "palette index": png_file(4, 3, 8, 3, _simple(ctype=3), [pal]),
        "PLTE chunk in a grey image": png_file(4, 3, 8, 0, _simple(ctype=0), [pal]),
        "invalid PLTE chunk length 4": png_file(4, 3, 8, 3, _simple(ctype=3),
                                                [chunk(b"PLTE", bytes(4))]),
        "tRNS chunk has 3 entries": png_file(4, 3, 8, 3, _simple(ctype=3),
                                             [chunk(b"PLTE", bytes(6)), chunk(b"tRNS", bytes(3))]),
        "invalid tRNS chunk length 2 for a RGB": png_file(4, 3, 8, 2, s,
                                                          [chunk(b"tRNS", bytes(2))]),
        "tRNS chunk in a RGBA image": png_file(4, 3, 8, 6, _simple(ctype=6),
                                               [chunk(b"tRNS", bytes(6))]),
        "unexpected critical chunk ABCD": png_file(4, 3, 8, 2, s, [chunk(b"ABCD", b"")]),
        "unexpected critical chunk IHDR": png_file(4, 3, 8, 2, s, [ihdr(4, 3, 8, 2)]),
        "invalid chunk type": png_file(4, 3, 8, 2, s, [chunk(b"a1b2", b"")]),
        "first chunk must be a 13-byte IHDR": png.SIGNATURE + chunk(b"IDAT", b"x" * 13) + end,
        "IEND chunk is not empty": png.SIGNATURE + ihdr(4, 3, 8, 2)
        + chunk(b"IDAT", zlib.compress(s)) + chunk(b"IEND", b"x"),
        "invalid length": png.SIGNATURE + ihdr(4, 3, 8, 2) + struct.pack(">I4s", 2**31, b"IDAT")
        + bytes(100),
    }
    for i, (words, data) in enumerate(cases.items()):
        path = _write(tmp_path, data, f"case{i}.png")
        with pytest.raises(ValueError) as e:
            png.read_png(path, native=impl)
        check_error(e, str(path), words)
    # ancillary chunks (known or not) anywhere are ignored; so is data after IEND
    ok = png_file(4, 3, 8, 2, s, [chunk(b"abCD", b"whatever"), chunk(b"gAMA", bytes(4))])
    ok = ok[:-12] + chunk(b"zzZz", b"late") + ok[-12:] + b"trailing garbage"
    img = png.read_png(_write(tmp_path, ok, "ok.png"), native=impl)
    assert img.shape == (3, 4, 3)


def test_transparency_chunks(tmp_path, impl):
    # grey 16-bit with a transparent value; RGB 8-bit with a transparent colour; palette alpha
    g = np.array([[0, 1000, 65535], [1000, 7, 1000]], np.uint16)[..., None]
    data = png_file(3, 2, 16, 0, spec_filter(pack_rows(g, 16), [0, 4], 2),
                    [chunk(b"tRNS", struct.pack(">H", 1000))])
    img = png.read_png(_write(tmp_path, data, "g.png"), native=impl)
    assert img.shape == (2, 3, 2)
    np.testing.assert_array_equal(img[..., 0], (g[..., 0] / 65535).astype(np.float32))
    np.testing.assert_array_equal(img[..., 1], [[1, 0, 1], [0, 1, 0]])
    # a key outside a 2-bit image's range matches nothing
    g2 = np.array([[0, 1, 2, 3]])[..., None]
    data = png_file(4, 1, 2, 0, spec_filter(pack_rows(g2, 2), [0], 1),
                    [chunk(b"tRNS", struct.pack(">H", 257))])
    img = png.read_png(_write(tmp_path, data, "g2.png"), native=impl)
    np.testing.assert_array_equal(img[..., 1], [[1, 1, 1, 1]])
    rgb = np.array([[[1, 2, 3], [1, 2, 4], [1, 2, 3]]], np.uint8)
    data = png_file(3, 1, 8, 2, spec_filter(pack_rows(rgb, 8), [1], 3),
                    [chunk(b"tRNS", struct.pack(">HHH", 1, 2, 3))])
    path = _write(tmp_path, data, "rgb.png")
    assert png.read_png_size(path) == (3, 1, 4)
    np.testing.assert_array_equal(png.read_png(path, native=impl)[..., 3], [[0, 1, 0]])
    pal = bytes([10, 20, 30, 40, 50, 60, 70, 80, 90])
    idx = np.array([[0, 1, 2, 1]])[..., None]
    data = png_file(4, 1, 4, 3, spec_filter(pack_rows(idx, 4), [0], 1),
                    [chunk(b"PLTE", pal), chunk(b"tRNS", bytes([0, 128]))])
    img = png.read_png(_write(tmp_path, data, "p.png"), native=impl)
    np.testing.assert_array_equal(img * 255, np.array([[[10, 20, 30, 0], [40, 50, 60, 128],
                                                         [70, 80, 90, 255], [40, 50, 60, 128]]],
                                                       np.float32))


@pytest.mark.parametrize("w,h", [(1, 1), (1, 9), (9, 1), (3, 5), (8, 8), (17, 11)])
@pytest.mark.parametrize("ctype,depth", [(0, 1), (0, 4), (3, 2), (2, 16), (6, 8)])
def test_adam7_small_sizes(tmp_path, impl, w, h, ctype, depth):
    # Interlaced streams built here pass by pass (empty passes have no rows at all).
    rng = np.random.default_rng(w * 31 + h)
    spp = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}[ctype]
    samples = rng.integers(0, 2**depth if ctype != 3 else 3, (h, w, spp))
    extra = [chunk(b"PLTE", bytes(range(9)))] if ctype == 3 else []
    bpp = max(1, spp * depth // 8)
    stream = b""
    for x0, y0, dx, dy in png._ADAM7:
        sub = samples[y0::dy, x0::dx]
        if sub.size:
            types = list(rng.integers(0, 5, sub.shape[0]))
            stream += spec_filter(pack_rows(sub, depth), types, bpp)
    data = png_file(w, h, depth, ctype, stream, extra, interlace=1)
    img = png.read_png(_write(tmp_path, data, "i.png"), native=impl)
    if ctype == 3:
        expected = np.arange(9, dtype=np.uint8).reshape(3, 3)[samples[..., 0]] / 255
    else:
        expected = samples / (2**depth - 1)
    np.testing.assert_array_equal(img, expected.astype(np.float32))


def test_errors_from_a_path_object_name_the_path(tmp_path):
    path = _write(tmp_path, b"nope")
    with pytest.raises(ValueError) as e:
        png.read_png(path)
    check_error(e, str(path))
    with pytest.raises(FileNotFoundError):
        png.read_png(tmp_path / "missing.png")
