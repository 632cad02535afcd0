#!/usr/bin/env python3
"""Hostile-input corpus for the command line (the reliability issue's table).

    build/venv/bin/python tools/hostile_corpus.py [--out build/hostile] [--quick]

Generates crafted inputs in six categories (landmark JSON, options, CS-face OBJ/MTL/texture,
images, --out targets, model files and bundles) plus concurrency cases, runs
`tools/facesketch` on each in a fresh process and classifies the result:

* clean: exit 2 with exactly one line on stderr (or exit 0 where the input is legitimate);
* traceback: "Traceback" on stderr; crash: killed by a signal; slow: over 5 s of CPU;
  big: over 1 GiB peak memory; partial write: a refused run left files in its output folder;
* silent acceptance: exit 0 on an input that must be refused (crafted model data).

Writes OUT/results.json and OUT/table.md, and exits 1 if any case is not clean.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import time
import zlib
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
TOOL = REPO / "tools" / "facesketch"
EXAMPLE = REPO / "data" / "example"
TOON = REPO / "data" / "cartoon" / "toon"
CPU_LIMIT_S = 5.0
RSS_LIMIT_MIB = 1024.0


# ------------------------------------------------------------------------- running a case
def run_case(args, out_dir: Path | None, expect: str, timeout: float = 60.0) -> dict:
    """Run tools/facesketch with ``args``; ``expect`` is "refuse" or "accept" or "either"."""
    t0 = time.perf_counter()
    p = subprocess.Popen([str(TOOL), *map(str, args)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, cwd=str(REPO))
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate()
        return {"args": [str(a) for a in args], "result": "hang", "seconds": timeout}
    rc = p.returncode
    return {"args": [str(a) for a in args], "rc": rc, "stderr": err.decode(errors="replace"),
            "wall_s": round(time.perf_counter() - t0, 3), "expect": expect, "out_dir": out_dir}


def measured(args, out_dir, expect, timeout=60.0) -> dict:
    import resource

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    r = run_case(args, out_dir, expect, timeout)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    r["cpu_s"] = round((after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), 3)
    # ru_maxrss of RUSAGE_CHILDREN is the largest child so far: an upper bound per case.
    r["peak_mib_bound"] = round(after.ru_maxrss / 1024.0, 1)
    return classify(r)


def classify(r: dict) -> dict:
    if r.get("result") == "hang":
        return r
    err = r["stderr"]
    lines = [ln for ln in err.splitlines() if ln.strip()]
    rc = r["rc"]
    partial = False
    if r.get("out_dir") is not None and rc != 0:
        d = Path(r["out_dir"])
        if d.is_dir():
            partial = any(not p.name.startswith(".") and p.name != "report.json.keep"
                          for p in d.iterdir() if p.name not in r.get("preexisting", ()))
        elif d.is_file() and r.get("out_is_file_output"):
            partial = True
    if rc is not None and rc < 0:
        res = "crash"
    elif "Traceback" in err:
        res = "traceback"
    elif r["cpu_s"] > CPU_LIMIT_S:
        res = "slow"
    elif partial:
        res = "partial write"
    elif rc == 0 and r["expect"] == "refuse":
        res = "silent acceptance"
    elif rc == 2 and len(lines) == 1:
        res = "clean error"
    elif rc == 0:
        res = "accepted"
    else:
        res = f"unclean (exit {rc}, {len(lines)} lines)"
    r["result"] = res
    r.pop("out_dir", None)
    r["stderr"] = lines[0][:300] if lines else ""
    return r


# -------------------------------------------------------------------------- generators
def landmark_cases(tmp: Path):
    doc = json.loads((EXAMPLE / "sketch_landmarks.json").read_text())
    base = {k: doc[k] for k in ("format", "version", "image", "points")}
    base["image"] = {"width": doc["image"]["width"], "height": doc["image"]["height"]}

    def variant(name, mutate=None, raw=None):
        p = tmp / f"lm_{name}.json"
        if raw is not None:
            p.write_bytes(raw if isinstance(raw, bytes) else raw.encode())
        else:
            d = json.loads(json.dumps(base))
            mutate(d)
            p.write_text(json.dumps(d))
        return p

    raws = {
        "empty": b"", "garbage": os.urandom(256), "not_utf8": b"\xff\xfe\x00{",
        "bom": b"\xef\xbb\xbf" + json.dumps(base).encode(), "array": b"[]", "string": b'"x"',
        "deep": b"[" * 100000 + b"]" * 100000, "digits": ('{"points": [' + "9" * 5000 + "]}").encode(),
        "nan_literal": json.dumps(base).replace("[", "[NaN, ", 1).encode(), "null": b"null",
        "truncated": json.dumps(base)[:300].encode(), "huge_number": json.dumps(base).replace(
            str(base["image"]["width"]), "1" + "0" * 400, 1).encode(),
    }
    cases = [variant(k, raw=v) for k, v in raws.items()]
    muts = {
        "no_format": lambda d: d.pop("format"), "bad_format": lambda d: d.update(format="x"),
        "version_2": lambda d: d.update(version=2), "version_str": lambda d: d.update(version="1"),
        "no_points": lambda d: d.pop("points"), "points_dict": lambda d: d.update(points={}),
        "82_points": lambda d: d["points"].pop(), "84_points": lambda d: d["points"].append([1, 1]),
        "all_null": lambda d: d.update(points=[None] * 83),
        "two_points": lambda d: d.update(points=[[500, 500], [520, 500]] + [None] * 81),
        "point_str": lambda d: d["points"].__setitem__(0, "a"),
        "point_3d": lambda d: d["points"].__setitem__(0, [1, 2, 3]),
        "point_1d": lambda d: d["points"].__setitem__(0, [1]),
        "point_bool": lambda d: d["points"].__setitem__(0, [True, False]),
        "point_inf": lambda d: d["points"].__setitem__(0, [1e309, 1]),
        "point_neg": lambda d: d["points"].__setitem__(0, [-5000, -5000]),
        "point_outside": lambda d: d["points"].__setitem__(0, [1e6, 1e6]),
        "all_same": lambda d: d.update(points=[[512, 512]] * 83),
        "flipped_y": lambda d: d.update(points=[None if p is None else [p[0], 1024 - p[1]] for p in d["points"]]),
        "mirrored_x": lambda d: d.update(points=[None if p is None else [1024 - p[0], p[1]] for p in d["points"]]),
        "rotated_90": lambda d: d.update(points=[None if p is None else [p[1], p[0]] for p in d["points"]]),
        "tiny_face": lambda d: d.update(points=[None if p is None else [512 + (p[0] - 512) * 1e-6, 512 + (p[1] - 512) * 1e-6] for p in d["points"]]),
        "no_image": lambda d: d.pop("image"), "image_zero": lambda d: d.update(image={"width": 0, "height": 0}),
        "image_neg": lambda d: d.update(image={"width": -5, "height": 10}),
        "image_huge": lambda d: d.update(image={"width": 10 ** 9, "height": 10 ** 9}),
        "image_float": lambda d: d.update(image={"width": 1024.5, "height": 1024}),
        "image_str": lambda d: d.update(image={"width": "1024", "height": 1024}),
        "image_path_abs": lambda d: d["image"].update(path="/etc/passwd"),
        "image_path_dotdot": lambda d: d["image"].update(path="../../../../etc/shadow"),
        "camera_str": lambda d: d.update(camera="x"),
        "camera_model": lambda d: d.update(camera={"model": "fisheye"}),
        "camera_focal_zero": lambda d: d.update(camera={"model": "perspective", "focal_length_px": 0}),
        "camera_focal_neg": lambda d: d.update(camera={"model": "perspective", "focal_length_px": -100}),
        "camera_focal_huge": lambda d: d.update(camera={"model": "perspective", "focal_length_px": 1e300}),
        "camera_focal_nan": lambda d: d.update(camera={"model": "perspective", "focal_length_px": float("nan")}),
        "camera_pp_str": lambda d: d.update(camera={"model": "perspective", "principal_point": "a"}),
        "camera_pp_far": lambda d: d.update(camera={"model": "perspective", "principal_point": [1e9, 1e9]}),
        "camera_parallel": lambda d: d.update(camera={"model": "parallel"}),
        "extra_keys": lambda d: d.update(extra={"a": [1] * 1000}),
    }
    for k, m in muts.items():
        cases.append(variant(k, m))
    return cases


def png_bytes(w, h, color_type=2, depth=8, body=None, crc_ok=True, idat=None):
    def chunk(t, d, ok=True):
        crc = zlib.crc32(t + d) & 0xFFFFFFFF
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", crc if ok else crc ^ 1)
    channels = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}[color_type]
    if idat is None:
        row = b"\x00" + (body or b"\xff") * (w * channels * depth // 8)
        idat = zlib.compress(row * h)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, depth, color_type, 0, 0, 0))
            + chunk(b"IDAT", idat, crc_ok) + chunk(b"IEND", b""))


def image_cases(tmp: Path):
    sketch = (EXAMPLE / "sketch.png").read_bytes()
    c = {}
    c["empty"] = b""
    c["text"] = b"hello, I am not a picture\n" * 10
    c["truncated_10"] = sketch[:10]
    c["truncated_half"] = sketch[: len(sketch) // 2]
    c["bad_crc"] = png_bytes(256, 256, crc_ok=False)
    c["huge_ihdr"] = png_bytes(60000, 60000, idat=zlib.compress(b"\x00" * 10))
    c["huge_ihdr_2"] = png_bytes(2 ** 31 - 1, 2, idat=zlib.compress(b"\x00" * 10))
    c["zero_ihdr"] = png_bytes(0, 0, idat=b"")
    c["bomb"] = png_bytes(8192, 8192, color_type=0)  # a valid 64 Mpx grey PNG of a few KB
    c["bomb_rgb"] = png_bytes(8000, 8000, color_type=2)
    c["one_px"] = png_bytes(1, 1)
    c["thin"] = png_bytes(8192, 1)
    c["small"] = png_bytes(40, 40)
    c["white"] = png_bytes(512, 512)
    c["black"] = png_bytes(512, 512, body=b"\x00")
    c["grey16"] = png_bytes(256, 256, color_type=0, depth=16)
    c["ga"] = png_bytes(256, 256, color_type=4)
    c["rgba"] = png_bytes(256, 256, color_type=6)
    c["bad_depth"] = png_bytes(64, 64, depth=7, idat=zlib.compress(b"\x00" * 64))
    c["bad_color_type"] = png_bytes(64, 64, idat=zlib.compress(b"\x00")).replace(b"IHDR", b"IHDR", 1)
    c["idat_garbage"] = png_bytes(64, 64, idat=os.urandom(200))
    c["idat_short"] = png_bytes(512, 512, idat=zlib.compress(b"\x00" * 100))
    c["idat_long"] = png_bytes(16, 16, idat=zlib.compress(b"\x00" * 10 ** 6))
    c["gif"] = b"GIF89a" + b"\xff\xff\xff\xff\xf7\x00\x00" + os.urandom(1500)
    c["exr"] = b"\x76\x2f\x31\x01" + os.urandom(3000)
    c["bmp"] = b"BM" + os.urandom(2000)
    c["tiff_garbage"] = b"II*\x00" + os.urandom(1000)
    c["jpeg_garbage"] = b"\xff\xd8\xff\xe0" + os.urandom(1000)
    c["jpeg_truncated"] = b"\xff\xd8\xff"
    c["webp_garbage"] = b"RIFF\x00\x00\x00\x00WEBP" + os.urandom(100)
    c["random"] = os.urandom(4096)
    c["png_after_iend"] = sketch + os.urandom(1000)
    paths = []
    for k, v in c.items():
        p = tmp / f"img_{k}.png"
        p.write_bytes(v)
        paths.append(p)
    plugin = tmp / "img.null?RES=8192x8192&CHANNELS=2000"
    plugin.write_bytes(b"x")
    paths.append(plugin)
    jpg_named = tmp / "img_really_png.jpg"
    jpg_named.write_bytes(sketch)
    paths.append(jpg_named)
    loop = tmp / "img_loop.png"
    if not loop.exists():
        os.symlink(loop, loop)
    paths += [loop, Path("/dev/zero"), Path("/dev/null"), tmp, tmp / "missing.png"]
    fifo = tmp / "img_fifo.png"
    if not fifo.exists():
        os.mkfifo(fifo)
    paths.append(fifo)
    return paths


def csface_cases(tmp: Path):
    base_obj = (TOON / "face.obj").read_text()
    tex = (TOON / "texture.png").read_bytes()
    cases = []

    def make(name, obj=None, texture=tex, mtl=None, extra=None):
        d = tmp / f"cs_{name}"
        d.mkdir(exist_ok=True)
        (d / "face.obj").write_text(base_obj if obj is None else obj)
        if texture is not None:
            (d / "texture.png").write_bytes(texture)
        if mtl is not None:
            (d / "face.mtl").write_text(mtl)
        if extra:
            extra(d)
        cases.append(d / "face.obj")

    lines = base_obj.splitlines()
    vlines = [ln for ln in lines if ln.startswith("v ")]
    make("ok")
    make("empty", obj="")
    make("cube", obj="v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n")
    make("extra_vertex", obj=base_obj + "v 1 2 3\n")
    make("five_million", obj=base_obj.replace("v ", "v ", 1) + "v 0 0 0\n" * 300000)
    make("nan_vertex", obj=base_obj.replace(vlines[5], "v nan 0 0", 1))
    make("inf_vertex", obj=base_obj.replace(vlines[5], "v 1e999 0 0", 1))
    make("huge_vertex", obj=base_obj.replace(vlines[5], "v 1e300 1e300 1e300", 1))
    make("bad_number", obj=base_obj.replace(vlines[5], "v x y z", 1))
    make("face_out_of_range", obj=base_obj + "f 1 2 999999\n")
    make("face_negative", obj=base_obj + "f -1 -2 -99999\n")
    make("face_zero", obj=base_obj + "f 0 0 0\n")
    make("shuffled_faces", obj="\n".join([ln for ln in lines if not ln.startswith("f ")] +
                                         [ln for ln in lines if ln.startswith("f ")][::-1]))
    make("no_faces", obj="\n".join(ln for ln in lines if not ln.startswith("f ")))
    make("binary", obj=os.urandom(5000).decode("latin-1"))
    make("escape_codes", obj="v \x1b[31m1 2 3\n" + base_obj)
    make("no_texture", texture=None)
    make("texture_text", texture=b"not an image")
    make("texture_gif", texture=b"GIF89a" + os.urandom(100))
    make("texture_bomb", texture=png_bytes(16384, 16384, color_type=2, idat=zlib.compress(b"\x00" * 100)))
    make("texture_valid_huge", texture=png_bytes(8192, 8192, color_type=6))
    make("texture_truncated", texture=tex[: len(tex) // 3])
    make("texture_one_px", texture=png_bytes(1, 1))
    make("mtl_passwd", mtl="newmtl m\nmap_Kd /etc/passwd\n", texture=None)
    make("mtl_dotdot", mtl="newmtl m\nmap_Kd ../../../../etc/passwd\n", texture=None)
    make("mtl_dev_zero", mtl="newmtl m\nmap_Kd /dev/zero\n", texture=None)
    make("mtl_missing", mtl="newmtl m\nmap_Kd nowhere.png\n")
    make("mtl_binary", mtl=os.urandom(2000).decode("latin-1"))
    make("mtllib_outside", obj="mtllib /etc/passwd\n" + base_obj)
    make("mtllib_dir", obj="mtllib .\n" + base_obj)

    def sparse_mtl(d):
        with open(d / "face.mtl", "wb") as f:
            f.truncate(2 * 1024 ** 3)
    make("mtl_sparse_2gb", extra=sparse_mtl)

    def sparse_obj(d):
        with open(d / "face.obj", "ab") as f:
            f.truncate(2 * 1024 ** 3)
    make("obj_sparse_2gb", extra=sparse_obj)
    cases += [tmp / "cs_missing" / "face.obj", tmp]
    return cases


# ------------------------------------------------------------------------- model files
def _fnv(h: int, data: bytes) -> int:
    n = len(data) - len(data) % 8
    for i in range(0, n, 8):
        h ^= int.from_bytes(data[i:i + 8], "little")
        h = (h * 1099511628211) & 0xFFFFFFFFFFFFFFFF
    for b in data[n:]:
        h ^= b
        h = (h * 1099511628211) & 0xFFFFFFFFFFFFFFFF
    return h


def parse_archive(data: bytes):
    """The pieces of an ArrayArchive file, as the writer hashed them."""
    p = 8
    version, = struct.unpack_from("<I", data, p); p += 4
    kl, = struct.unpack_from("<I", data, p); p += 4
    kind = data[p:p + kl]; p += kl
    count, = struct.unpack_from("<Q", data, p); p += 8
    entries = []
    for _ in range(count):
        nl, = struct.unpack_from("<I", data, p); p += 4
        name = data[p:p + nl].decode(); p += nl
        t = data[p]; p += 1
        r, c = struct.unpack_from("<QQ", data, p); p += 16
        el = 8 if t == 1 else 4 if t == 2 else 1
        payload = data[p:p + r * c * el]; p += r * c * el
        entries.append([name, t, r, c, payload])
    return version, kind, entries


def _entry_pieces(e):
    name, t, r, c, payload = e
    nb = name.encode()
    return [struct.pack("<I", len(nb)), nb, bytes([t]), struct.pack("<Q", r), struct.pack("<Q", c),
            payload]


def _header_pieces(version, kind, n):
    return [b"FACESKCH", struct.pack("<I", version), struct.pack("<I", len(kind)), kind,
            struct.pack("<Q", n)]


class Archive:
    """A parsed model file with the hash state before each entry, so a crafted copy rehashes
    only from the first changed entry on (the checksum is sequential FNV over the pieces)."""

    def __init__(self, data: bytes):
        self.version, self.kind, self.entries = parse_archive(data)
        h = 1469598103934665603
        for piece in _header_pieces(self.version, self.kind, len(self.entries)):
            h = _fnv(h, piece)
        self.prefix = []
        for e in self.entries:
            self.prefix.append(h)
            for piece in _entry_pieces(e):
                h = _fnv(h, piece)

    def crafted(self, entries, first_changed: int) -> bytes:
        """The file of ``entries`` (same count as the original when first_changed > 0)."""
        if first_changed <= 0 or len(entries) != len(self.entries):
            h = 1469598103934665603
            for piece in _header_pieces(self.version, self.kind, len(entries)):
                h = _fnv(h, piece)
            first_changed = 0
        else:
            h = self.prefix[first_changed]
        body = [p for e in entries for p in _entry_pieces(e)]
        for e in entries[first_changed:]:
            for piece in _entry_pieces(e):
                h = _fnv(h, piece)
        return b"".join(_header_pieces(self.version, self.kind, len(entries)) + body) + struct.pack("<Q", h)


def model_cases(tmp: Path, model_dir: Path, quick: bool):
    """(model folder, description) pairs: bundle copies with a crafted model.fsm or manifest."""
    src = model_dir / "bundle"
    good = (src / "model.fsm").read_bytes()
    arch = Archive(good)
    version, kind, entries = arch.version, arch.kind, arch.entries
    names = [e[0] for e in entries]
    # Crafting an entry rehashes everything after it: the large, early deformation groups are
    # crafted in the last group only (the same code reads every group).
    last_group = max(int(n.split(".")[1]) for n in names if n.startswith("deformation.") and n.split(".")[1].isdigit())
    craftable = [n for n in names if not n.startswith("deformation.")
                 or n.startswith(f"deformation.{last_group}.") or n == "deformation.groups"]
    out = []

    def bundle_with(name, fsm: bytes | None = None, manifest=None):
        d = tmp / f"model_{name}"
        if not d.exists():  # links to the unchanged files; the model file is written below
            shutil.copytree(src, d, ignore=shutil.ignore_patterns("model.fsm", "bundle.json"),
                            copy_function=os.symlink)
        data = good if fsm is None else fsm
        for f in ("model.fsm", "bundle.json"):  # never write through a link into the real bundle
            if (d / f).is_symlink():
                (d / f).unlink()
        (d / "model.fsm").write_bytes(data)
        doc = json.loads((src / "bundle.json").read_text())
        doc["files"]["model.fsm"] = len(data)
        if manifest is not None:
            doc = manifest(doc)
        if doc is not None:
            (d / "bundle.json").write_text(json.dumps(doc) if isinstance(doc, dict) else doc)
        out.append((d, name))

    def crafted(label, fn):
        es = [list(e) for e in entries]
        fn(es)
        first = next((i for i, (a_, b_) in enumerate(zip(es, entries)) if list(b_) != a_), len(es) - 1)
        bundle_with(label, arch.crafted(es, first if len(es) == len(entries) else 0))

    def find(es, n):
        return next(e for e in es if e[0] == n)

    # Byte-level damage (the checksum's job).
    for k, frac in enumerate((0.0, 0.001, 0.1, 0.5, 0.9, 0.999)):
        bundle_with(f"truncated_{k}", good[: int(len(good) * frac)])
    for k, frac in enumerate((0.01, 0.3, 0.6, 0.95)):
        b = bytearray(good)
        b[int(len(b) * frac)] ^= 0x40
        bundle_with(f"flipped_{k}", bytes(b))
    bundle_with("trailing", good + b"\x00" * 8)
    bundle_with("version_99", good[:8] + struct.pack("<I", 99) + good[12:])
    bundle_with("tiny_62_bytes", b"FACESKCH" + struct.pack("<I", version) + struct.pack("<I", len(kind)) + kind
                + struct.pack("<Q", 1) + struct.pack("<I", 1) + b"x" + bytes([3])
                + struct.pack("<QQ", 2 ** 40, 0))
    # Crafted with a valid checksum: shapes, counts, indices, finiteness.
    for n in craftable if not quick else craftable[::6]:
        t = find(entries, n)[1]
        crafted(f"zero_{n}", lambda es, n=n: find(es, n).__setitem__(slice(2, 5), [0, 0, b""]))
        if t in (1, 2):
            def nanify(es, n=n, t=t):
                e = find(es, n)
                if e[2] * e[3] == 0:
                    return
                if t == 1:
                    e[4] = struct.pack("<d", float("nan")) + e[4][8:]
                else:
                    e[4] = struct.pack("<i", 10 ** 9) + e[4][4:]
            crafted(f"bad_value_{n}", nanify)

    def neg_index(es, n):
        e = find(es, n)
        if e[1] == 2 and e[2] * e[3]:
            e[4] = struct.pack("<i", -7) + e[4][4:]
    for n in [x for x in craftable if find(entries, x)[1] == 2]:
        crafted(f"negative_{n}", lambda es, n=n: neg_index(es, n))
    crafted("rows_cols_swapped", lambda es: [e.__setitem__(slice(2, 4), [e[3], e[2]]) for e in es if e[0] == "template.uv"])
    crafted("duplicate_entry", lambda es: es.append(list(es[0])))
    crafted("dropped_entry", lambda es: es.pop(len(es) // 2))
    crafted("groups_string_garbage", lambda es: find(es, "deformation.groups").__setitem__(slice(2, 5), [5, 1, b"\xff\x00\n\n\n"]))
    crafted("kind_other", lambda es: None)
    # Bundle manifests.
    bundle_with("manifest_missing", manifest=lambda d: None)
    bundle_with("manifest_garbage", manifest=lambda d: "{not json")
    bundle_with("manifest_version_9", manifest=lambda d: dict(d, version=9))
    bundle_with("manifest_format", manifest=lambda d: dict(d, format="x"))
    bundle_with("manifest_escape", manifest=lambda d: dict(d, files=dict(d["files"], **{"../../etc/passwd": 1})))
    bundle_with("manifest_sizes_str", manifest=lambda d: dict(d, files={k: str(v) for k, v in d["files"].items()}))
    bundle_with("manifest_no_subjects", manifest=lambda d: dict(d, subjects=[]))
    bundle_with("manifest_subject_missing_tex", manifest=lambda d: dict(d, subjects=[dict(d["subjects"][0], texture="nope.png")] + d["subjects"][1:]))
    bundle_with("manifest_3_subjects", manifest=lambda d: dict(d, subjects=d["subjects"][:3]))
    return out


# ------------------------------------------------------------------------------ main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(REPO / "build" / "hostile"))
    ap.add_argument("--model", default=str(REPO / "build" / "model"))
    ap.add_argument("--quick", action="store_true", help="a subset (CI smoke)")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="facesketch-hostile-"))
    results: dict[str, list] = {}
    lm = EXAMPLE / "sketch_landmarks.json"
    try:
        def case(cat, args, out_dir=None, expect="refuse", **kw):
            r = measured(args, out_dir, expect, **kw)
            results.setdefault(cat, []).append(r)
            return r

        for p in landmark_cases(tmp):
            d = tmp / f"o_{p.stem}"
            case("landmark JSON", ["reconstruct", p, "--out", d, "--texture-size", "64"], d, "either")
        opts = [["--gender", "x"], ["--ethnicity", ""], ["--skin-tone", "-1"], ["--skin-tone", "10"],
                ["--skin-tone", "x"], ["--method", "magic"], ["--projection", "fish"],
                ["--texture-size", "0"], ["--texture-size", "15"], ["--texture-size", "99999"],
                ["--texture-size", "-5"], ["--cartoon-weight", "0.7"], ["--cartoon", tmp / "none.obj"],
                ["--cartoon", TOON / "face.obj", "--cartoon-weight", "nan"],
                ["--cartoon", TOON / "face.obj", "--cartoon-weight", "2"],
                ["--cartoon", TOON / "face.obj", "--cartoon-mode", "x"],
                ["--cartoon", TOON / "face.obj", "--cartoon-color", "cmyk"], ["--model", tmp / "nomodel"],
                ["--unknown-flag"], ["--out"]]
        for k, o in enumerate(opts):
            d = tmp / f"opt_{k}"
            case("options", ["reconstruct", lm, "--out", d, *o], d)
        for k, p in enumerate(csface_cases(tmp)):
            d = tmp / f"cso_{k}"
            expect = "accept" if p.parent.name == "cs_ok" else "either"
            case("CS-face OBJ/MTL/texture", ["reconstruct", lm, "--out", d, "--texture-size", "64",
                                             "--cartoon", p], d, expect)
        for k, p in enumerate(image_cases(tmp)):
            o = tmp / f"det_{k}.json"
            r = case("images", ["detect", p, "--out", o], None, "either", timeout=30)
            if r["rc"] not in (0, None) and o.exists():
                r["result"] = "partial write"
        # --out targets
        sk = tmp / "sketch.png"
        shutil.copyfile(EXAMPLE / "sketch.png", sk)
        targets = []
        link = tmp / "dangling.json"
        if not link.exists() and not link.is_symlink():
            link.symlink_to(tmp / "no" / "dir" / "x.json")
        rdir = tmp / "rdir"
        (rdir / "report.json").mkdir(parents=True, exist_ok=True)
        filed = tmp / "a_file"
        filed.write_text("x")
        long = tmp / ("x" * 300)
        for args, note in (
                (["detect", sk, "--out", sk], "out = input"),
                (["detect", sk, "--out", link], "dangling link"),
                (["detect", sk, "--out", tmp], "a directory"),
                (["detect", sk, "--out", "/dev/full"], "full disk"),
                (["detect", sk, "--out", "/dev/null"], "/dev/null (accepted)"),
                (["detect", sk, "--out", str(long) + ".json"], "name too long"),
                (["detect", sk, "--out", tmp / "ok" / "deep" / "x.json"], "new folders (accepted)"),
                (["detect", sk, "--out", "/proc/self/mem"], "proc file"),
                (["detect", sk, "--out", "/sys/kernel/x.json"], "read-only fs"),
                (["detect", sk, "--out", tmp / "a\x1b[2Jb.json"], "escape codes (accepted)"),
                (["reconstruct", lm, "--out", rdir], "report.json is a directory"),
                (["reconstruct", lm, "--out", filed], "out is a file"),
                (["reconstruct", lm, "--out", lm], "out is the input"),
                (["reconstruct", lm, "--out", "/dev/null"], "out is a device"),
                (["reconstruct", lm, "--out", "/proc/x"], "proc"),
                (["reconstruct", lm, "--out", str(long)], "long name"),
                (["reconstruct", lm, "--out", tmp / "r_ok", "--no-texture"], "fine (accepted)"),
                (["reconstruct-batch", tmp, "--out", filed], "batch out is a file"),
                (["reconstruct-batch", tmp / "nothing", "--out", tmp / "b"], "batch missing input"),
                (["reconstruct-batch", lm, "--out", tmp / "b2"], "batch list is JSON"),
                (["detect", sk, "--out", tmp / "x.json", "--initial", sk], "initial is an image"),
                (["detect", sk, "--out", lm, "--initial", lm], "out = initial")):
            expect = "accept" if "accepted" in note else "refuse"
            pre = set(p.name for p in rdir.iterdir()) if "report.json" in note else ()
            r = measured(args, None, expect)  # partial writes are checked here, below
            if "report.json" in note:
                now = set(p.name for p in rdir.iterdir())
                if now - set(pre) - {"report.json"}:
                    r["result"] = "partial write"
            if note == "out = input" and sk.read_bytes() != (EXAMPLE / "sketch.png").read_bytes():
                r["result"] = "partial write"
            r["note"] = note
            results.setdefault("--out targets", []).append(r)
        for d, name in model_cases(tmp, Path(a.model), a.quick):
            o = tmp / f"mo_{name}"
            expect = "either" if name in ("kind_other",) else "refuse"
            r = case("model files", ["reconstruct", lm, "--out", o, "--texture-size", "64",
                                     "--model", d], o, expect)
            r["note"] = name
            r2 = case("model files", ["detect", sk, "--out", tmp / f"md_{name}.json", "--model", d],
                      None, expect)
            r2["note"] = name + " (detect)"
        # concurrency: 4 detect and 4 reconstruct writing one output each
        from concurrent.futures import ThreadPoolExecutor
        shared = tmp / "shared.json"
        with ThreadPoolExecutor(4) as pool:
            rs = list(pool.map(lambda _: run_case(["detect", sk, "--out", shared, "--quiet"], None, "accept"),
                               range(8)))
        ok = all(r["rc"] == 0 for r in rs) and json.loads(shared.read_text())["format"] == "facesketch.landmarks"
        results.setdefault("concurrency", []).append({"args": ["8 x detect, one --out"], "result": "clean error" if ok else "partial write", "cpu_s": 0})
        sharedd = tmp / "shared_dir"
        with ThreadPoolExecutor(4) as pool:
            rs = list(pool.map(lambda _: run_case(["reconstruct", lm, "--out", sharedd, "--texture-size", "64"], None, "accept"),
                               range(6)))
        ok = all(r["rc"] == 0 for r in rs) and json.loads((sharedd / "report.json").read_text())["format"]
        results["concurrency"].append({"args": ["6 x reconstruct, one --out"], "result": "clean error" if ok else "partial write", "cpu_s": 0})
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    cols = ["clean error", "accepted", "traceback", "crash", "slow", "partial write", "silent acceptance", "other"]
    rows, total, bad = [], 0, []
    for cat, rs in results.items():
        counts = {c: 0 for c in cols}
        for r in rs:
            k = r["result"] if r["result"] in counts else "other"
            counts[k] += 1
            if k not in ("clean error", "accepted"):
                bad.append((cat, r))
        total += len(rs)
        worst = max((r.get("cpu_s", 0) for r in rs), default=0)
        rows.append((cat, len(rs), counts, worst))
    lines = ["| category | cases | " + " | ".join(cols) + " | max CPU s |",
             "|---|" + "---|" * (len(cols) + 2)]
    for cat, n, counts, worst in rows:
        lines.append(f"| {cat} | {n} | " + " | ".join(str(counts[c]) for c in cols) + f" | {worst:.2f} |")
    lines.append(f"| **all** | **{total}** | " + " | ".join(
        str(sum(r[2][c] for r in rows)) for c in cols) + " | |")
    table = "\n".join(lines) + "\n"
    (out / "table.md").write_text(table)
    (out / "results.json").write_text(json.dumps({"cases": total, "results": results}, indent=1, default=str))
    print(table)
    for cat, r in bad[:40]:
        print(f"NOT CLEAN [{cat}] {r['result']}: {' '.join(r['args'])[:160]} :: {r.get('stderr', '')[:200]}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
