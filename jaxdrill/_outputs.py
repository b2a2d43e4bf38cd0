"""A command's output folder: complete results or a recorded failure, never a mix.

New files are written into ``DIR/.partial-<pid>/`` and moved into ``DIR`` only when the whole
run has succeeded (a killed run leaves at most that hidden folder, which the next run removes).
``summary.json`` lists the files of the run (``"files"``), so the next run knows which earlier
outputs it replaces: figures not written again (``--no-plots``) are removed. A failed run writes
``summary.json`` with ``"status": "failed"`` and the error, and moves the earlier run's outputs
into ``DIR/previous/`` (kept, but not looking current); a later successful run removes it.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

__all__ = ["OutputFolder", "OutputError", "prepare_folder", "write_json_atomic"]

# outputs of `jaxdrill simulate` in folders written before summaries listed their files
KNOWN_OUTPUTS = ("result.csv", "result.parquet", "surface.png", "downhole.png", "elements.png",
                 "motor.png", "twodof.png")


class OutputError(ValueError):
    """An output path that cannot be used (a file where a folder is needed, no permission)."""


def prepare_folder(path, option="--out") -> Path:
    """``path`` as an existing folder (created with its parents); a clear error when a file is
    in the way."""
    p = Path(path)
    for q in [p, *p.parents]:
        if q.exists() and not q.is_dir():
            what = "is a file" if q == p else f"has the file {str(q)!r} as a parent"
            raise OutputError(f"{option} {str(p)!r} {what}; give a folder path (it is created "
                              "if missing)")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"{option} {str(p)!r}: cannot create the folder ({e.strerror or e}); "
                          "check the path and its permissions") from None
    if not os.access(p, os.W_OK):
        raise OutputError(f"{option} {str(p)!r}: the folder is not writable; choose another")
    return p


def write_json_atomic(path, obj) -> None:
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(json.dumps(obj, indent=2, default=_json_default))
    os.replace(tmp, path)


def _json_default(x):
    try:
        return x.item()
    except Exception:
        return str(x)


class OutputFolder:
    """See the module docstring. ``file(name)`` is where to write an output; ``commit(summary)``
    moves everything in; ``fail(error, summary)`` records the failure."""

    def __init__(self, path, option="--out", summary_name="summary.json"):
        self.path = prepare_folder(path, option)
        self.summary_path = self.path / summary_name
        for old in self.path.glob(".partial-*"):  # left by a killed run
            shutil.rmtree(old, ignore_errors=True)
        self.partial = self.path / f".partial-{os.getpid()}"
        self.partial.mkdir()
        self.earlier = self._earlier_outputs()

    def _earlier_outputs(self) -> list[str]:
        names = set()
        try:
            s = json.loads(self.summary_path.read_text())
            names |= {str(n) for n in s.get("files", []) if "/" not in str(n)}
        except (OSError, ValueError, AttributeError):
            pass
        names |= {n for n in KNOWN_OUTPUTS if (self.path / n).exists()}
        names.discard(self.summary_path.name)
        return sorted(n for n in names if (self.path / n).is_file())

    def file(self, name: str) -> Path:
        return self.partial / name

    def commit(self, summary: dict) -> list[Path]:
        """Move the new files in, remove earlier outputs not written again, write the summary
        (``status`` ok, ``files``); returns the final paths."""
        new = sorted(p.name for p in self.partial.iterdir())
        summary = dict(summary, status="ok", files=new + [self.summary_path.name])
        for n in new:
            os.replace(self.partial / n, self.path / n)
        for n in self.earlier:
            if n not in new:
                (self.path / n).unlink(missing_ok=True)
        shutil.rmtree(self.path / "previous", ignore_errors=True)
        write_json_atomic(self.summary_path, summary)
        shutil.rmtree(self.partial, ignore_errors=True)
        return [self.path / n for n in new] + [self.summary_path]

    def fail(self, error: str, summary: dict | None = None) -> Path:
        """Record a failure: the earlier outputs go to ``previous/``, the summary says why."""
        shutil.rmtree(self.partial, ignore_errors=True)
        moved = []
        if self.earlier:
            prev = self.path / "previous"
            shutil.rmtree(prev, ignore_errors=True)
            prev.mkdir()
            for n in self.earlier + [self.summary_path.name]:
                if (self.path / n).exists():
                    os.replace(self.path / n, prev / n)
                    moved.append(n)
        out = dict(summary or {}, status="failed", error=error, files=[self.summary_path.name])
        if moved:
            out["earlier_outputs_moved_to"] = "previous/"
        write_json_atomic(self.summary_path, out)
        return self.summary_path
