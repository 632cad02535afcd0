"""Many reconstructions with one model load: ``tools/facesketch reconstruct-batch`` and
``facesketch.api.FaceSketch.reconstruct_batch`` (bpy-free).

Each input landmark file gets its own output folder ``OUT/<name>/`` with the files of
``reconstruct``. A folder is made under a unique temporary name inside OUT and renamed into place
when complete, so OUT never holds a half-written result, and a finished one is skipped when the
batch is run again (resumable). Workers are forked after the model is loaded, so they share it.
``OUT/batch_report.json`` lists every input's status and time.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from . import landmark_file as _lf
from . import options as _options
from . import pipeline as _pipeline

REPORT = "batch_report.json"
TMP_PREFIX = ".facesketch-batch-"


def list_inputs(source: os.PathLike | str) -> list[Path]:
    """The landmark files of a folder (``*.json``, sorted), or of a list file (one path per
    line, relative to the list's folder; blank lines and ``#`` comments ignored)."""
    src = Path(source)
    if src.is_dir():
        return sorted(p for p in src.glob("*.json") if p.is_file())
    if not src.is_file():
        raise FileNotFoundError(f"{src}: no such landmark folder or list file")
    out = []
    for n, line in enumerate(src.read_text(encoding="utf-8").splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        p = Path(line)
        out.append(p if p.is_absolute() else src.parent / p)
    return out


def output_names(inputs: list[Path]) -> list[str]:
    """One output folder name per input (its file name without .json); duplicates refused."""
    names = [p.stem if p.suffix == ".json" else p.name for p in inputs]
    seen: dict[str, Path] = {}
    for name, p in zip(names, inputs):
        if name in seen:
            raise ValueError(f"{p}: same output name {name!r} as {seen[name]}")
        seen[name] = p
    return names


@dataclass
class Job:
    """What every input of a batch shares: the settings and outputs of pipeline.Request."""

    settings: object
    texture_size: int | None = _options.TEXTURE_SIZE.default
    cartoon: object = None  # a pipeline.Cartoon
    output: str = _options.OUTPUT.default    # pipeline.Request's output, iris and eyebrows
    iris: str = _options.IRIS.default
    eyebrows: str = _options.EYEBROWS.default
    # the per-vertex uncertainty.npz (uncertainty.py): off in a batch, which is for throughput
    # (about 5 ms CPU an item, as much as the rest of a no-texture reconstruction)
    uncertainty: bool = False
    report_head: dict = field(default_factory=lambda: {"format": "facesketch.report", "version": 1})


_REC = None  # the worker's Reconstructor (inherited through fork)
_JOB: Job | None = None


def _one(args) -> dict:
    """Reconstruct one input into ``out/name`` (temp folder, then rename). Never raises."""
    src, out, name = args
    t0 = time.perf_counter()
    final = Path(out) / name
    tmp = None
    try:
        lf = _lf.read(src)
        request = _pipeline.Request(lf, _JOB.settings, _JOB.texture_size, _JOB.cartoon,
                                    output=_JOB.output, iris=_JOB.iris, eyebrows=_JOB.eyebrows,
                                    uncertainty=_JOB.uncertainty)
        result = _pipeline.run(_REC, request)
        head = dict(_JOB.report_head, input=str(Path(src).resolve()), model_file=str(_REC.model_file))
        result.report["timings_ms"]["total"] = round((time.perf_counter() - t0) * 1000.0, 3)
        tmp = Path(tempfile.mkdtemp(prefix=f"{TMP_PREFIX}{name}-", dir=out))
        for fname, data in _pipeline.files(result, head).items():
            target = tmp / fname
            target.parent.mkdir(parents=True, exist_ok=True)  # parts/ of a head
            if isinstance(data, str):
                target.write_text(data, encoding="utf-8")
            elif isinstance(data, (bytes, bytearray)):
                target.write_bytes(data)
            else:
                data(target)
        os.chmod(tmp, 0o755)
        try:
            os.rename(tmp, final)
        except OSError:
            if (final / "report.json").is_file():  # a concurrent run finished it first
                shutil.rmtree(tmp, ignore_errors=True)
            else:
                raise
        return {"input": str(src), "output": name, "status": "done",
                "ms": round((time.perf_counter() - t0) * 1000.0, 2)}
    except (OSError, ValueError, RuntimeError, ArithmeticError) as exc:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        msg = str(exc) if str(exc).startswith(str(src)) else f"{src}: {exc}"
        return {"input": str(src), "output": name, "status": "failed", "error": msg.splitlines()[0]}


class _Progress:
    def __init__(self, total: int, stream=None, enabled: bool = True):
        self.total, self.done, self.failed, self.skipped = total, 0, 0, 0
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.t0 = time.perf_counter()
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last = -1.0

    def update(self, r: dict, force: bool = False) -> None:
        self.done += 1
        self.failed += r["status"] == "failed"
        self.skipped += r["status"] == "skipped"
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and not self.tty and now - self._last < 2.0 and self.done != self.total:
            return
        self._last = now
        rate = self.done / max(now - self.t0, 1e-9)
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        line = (f"reconstruct-batch [{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total}"
                f" ({rate:.1f}/s; {self.skipped} skipped, {self.failed} failed)")
        self.stream.write(("\r" + line) if self.tty else line + "\n")
        if self.tty and self.done == self.total:
            self.stream.write("\n")
        self.stream.flush()


def run(rec, job: Job, inputs: list[Path], out: os.PathLike | str, jobs: int = 1,
        progress: bool = True, stream=None) -> dict:
    """Reconstruct every input into ``out`` with ``jobs`` processes; returns the batch report
    (also written to ``out/batch_report.json``). Finished outputs are skipped."""
    global _REC, _JOB
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    for stale in out.glob(f"{TMP_PREFIX}*"):  # left by a killed run: never a result
        shutil.rmtree(stale, ignore_errors=True)
    names = output_names(inputs)
    if jobs < 1:
        raise ValueError(f"--jobs must be at least 1, got {jobs}")
    _REC, _JOB = rec, job
    if job.texture_size is not None:  # prepare once, before forking, so workers share it
        rec.texture_synthesizer(job.texture_size)
    rec.examples(rec.group_for(job.settings)[0])
    todo, results = [], []
    bar = _Progress(len(inputs), stream, progress)
    t0 = time.perf_counter()
    for src, name in zip(inputs, names):
        if (out / name / "report.json").is_file():
            r = {"input": str(src), "output": name, "status": "skipped"}
            results.append(r)
            bar.update(r)
        else:
            todo.append((str(src), str(out), name))
    if jobs == 1 or len(todo) <= 1:
        for a in todo:
            r = _one(a)
            results.append(r)
            bar.update(r)
    else:
        import multiprocessing as mp

        with mp.get_context("fork").Pool(jobs) as pool:
            for r in pool.imap_unordered(_one, todo, chunksize=4):
                results.append(r)
                bar.update(r)
    wall = time.perf_counter() - t0
    order = {n: k for k, n in enumerate(names)}
    results.sort(key=lambda r: order[r["output"]])
    done = [r for r in results if r["status"] == "done"]
    report = {"format": "facesketch.batch_report", "version": 1, "inputs": len(inputs),
              "done": len(done), "skipped": sum(r["status"] == "skipped" for r in results),
              "failed": sum(r["status"] == "failed" for r in results), "jobs": jobs,
              "wall_s": round(wall, 3),
              "per_second": round(len(done) / wall, 2) if done and wall > 0 else None,
              "items": results}
    tmp = out / f"{TMP_PREFIX}{REPORT}"
    tmp.write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    os.replace(tmp, out / REPORT)
    return report
