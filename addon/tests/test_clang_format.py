"""The C++ core follows the repository's .clang-format (clang-format 18.1.8, pinned in
tools/requirements/dev.txt): every native source, checked as clang-format --dry-run --Werror."""

import shutil
import subprocess
import sys
from pathlib import Path

from conftest import REPO, _require

SOURCES = sorted(p for p in (REPO / "native").rglob("*") if p.suffix in (".h", ".cpp"))


def _clang_format():
    exe = Path(sys.executable).parent / "clang-format"
    found = str(exe) if exe.is_file() else shutil.which("clang-format")
    if found is None:
        _require("clang-format not found (tools/requirements/dev.txt pins clang-format==18.1.8)")
    return found


def test_native_sources_are_clang_formatted():
    exe = _clang_format()
    version = subprocess.run([exe, "--version"], capture_output=True, text=True).stdout
    assert "18.1.8" in version, version  # another version formats some lines differently
    assert len(SOURCES) > 50 and (REPO / ".clang-format").is_file()
    r = subprocess.run([exe, "--dry-run", "--Werror", *map(str, SOURCES)], capture_output=True,
                       text=True, cwd=str(REPO))
    bad = sorted({ln.split(":")[0] for ln in r.stderr.splitlines() if ": error:" in ln})
    assert r.returncode == 0 and not bad, f"not clang-formatted: {bad}\n{r.stderr[:2000]}"


def test_the_check_finds_a_badly_formatted_file(tmp_path):
    exe = _clang_format()
    src = tmp_path / "bad.cpp"
    src.write_text("int  f( int x ){return x+1;}\n")
    (tmp_path / ".clang-format").write_text((REPO / ".clang-format").read_text())
    r = subprocess.run([exe, "--dry-run", "--Werror", str(src)], capture_output=True, text=True)
    assert r.returncode != 0 and "bad.cpp" in r.stderr
