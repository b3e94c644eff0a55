"""Which inputs a batch holds and what each output is called.

A spec is a path (file or folder, any format ``refine`` reads), a glob (``*``, ``?``, ``[``;
``**`` recurses) or ``@list.txt`` (one spec per line; blank lines and ``#`` comments skipped;
relative lines are relative to the list file's folder). Inputs are de-duplicated by resolved
path and keep their first-seen order.

Output names come from the input: the file's stem (a folder's name), prefixed by as many parent
folders as it takes to be unique among the batch's inputs (``a/run1/hmr4d_results.pt`` and
``b/run1/hmr4d_results.pt`` → ``a__run1__hmr4d_results.npz`` and ``b__run1__hmr4d_results.npz``).
Two inputs in one folder with one stem keep their extension (``walk_npz``, ``walk_pkl``).
Generic file names that HMR methods write in every output folder always carry their folder.
The naming depends only on the set of inputs, so a rerun with the same inputs finds its outputs.
"""
from __future__ import annotations

import glob
import hashlib
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

from ..io.npz import InputError

#: File stems that say nothing about the clip (each method writes them in every output folder).
GENERIC_STEMS = {"hmr4d_results", "wham_output", "camera", "results", "output", "smpl", "refined"}
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


@dataclass(frozen=True)
class BatchItem:
    """One input of a batch: ``input`` as given (resolved to an absolute path) and its ``output`` npz."""

    input: str
    output: str
    name: str


def _has_magic(s: str) -> bool:
    return any(c in s for c in "*?[")


def expand_inputs(specs: Iterable[str], _depth: int = 0) -> list[Path]:
    """Absolute input paths of ``specs`` (see the module docstring). Nonexistent plain paths are kept
    (their row will say "no such file"); a list file that cannot be read or a glob that matches
    nothing is an :class:`InputError`."""
    out: list[Path] = []
    seen: set = set()

    def add(p: Path):
        p = p.expanduser().absolute()
        key = str(p.resolve()) if p.exists() else str(p)
        if key not in seen:
            seen.add(key)
            out.append(p)

    for spec in specs:
        spec = str(spec)
        if spec.startswith("@"):
            lst = Path(spec[1:]).expanduser()
            if _depth > 4:
                raise InputError(f"{lst}: list files nested too deeply")
            try:
                lines = lst.read_text().splitlines()
            except (OSError, UnicodeDecodeError) as e:
                raise InputError(f"{lst}: cannot read the input list ({e.__class__.__name__}: {e})") from None
            sub = []
            for line in lines:
                line = line.strip()
                if not line or line.startswith("#"):
                    continue
                if not line.startswith("@") and not Path(line).expanduser().is_absolute():
                    line = str(lst.parent / line)
                sub.append(line)
            for p in expand_inputs(sub, _depth + 1):
                add(p)
        elif _has_magic(spec):
            hits = sorted(glob.glob(spec, recursive=True))
            if not hits:
                raise InputError(f"{spec}: the pattern matches no file or folder")
            for h in hits:
                add(Path(h))
        else:
            add(Path(spec))
    return out


def _leaf(p: Path) -> str:
    return p.name if p.is_dir() or not p.suffix else p.stem


def output_names(paths: Sequence[Path]) -> list[str]:
    """A unique, filesystem-safe output stem per input path (see the module docstring)."""
    parts = []
    # Same folder and stem (walk.npz, walk.pkl): keep the extension in the name (walk_npz, walk_pkl).
    stems: dict = {}
    for p in paths:
        stems.setdefault((str(p.parent), _leaf(p).lower()), []).append(p)
    for p in paths:
        leaf = _leaf(p)
        if len(stems[(str(p.parent), leaf.lower())]) > 1:
            leaf = p.name.replace(".", "_")
        chain = [leaf] + [q.name for q in p.parents if q.name]
        parts.append([_UNSAFE.sub("_", c) or "_" for c in chain])
    depth = [2 if (c[0].lower() in GENERIC_STEMS and len(c) > 1) else 1 for c in parts]

    def name(i):
        return "__".join(reversed(parts[i][:depth[i]]))

    while True:
        groups: dict = {}
        for i in range(len(paths)):
            groups.setdefault(name(i).lower(), []).append(i)  # case-insensitive file systems too
        clash = [g for g in groups.values() if len(g) > 1]
        grown = False
        for g in clash:
            for i in g:
                if depth[i] < len(parts[i]):
                    depth[i] += 1
                    grown = True
        if not clash or not grown:
            break
    names = [name(i) for i in range(len(paths))]
    counts: dict = {}
    for n in names:
        counts[n.lower()] = counts.get(n.lower(), 0) + 1
    # Still equal (e.g. a.pkl and a.npz in one folder): add a short hash of the full path.
    return [n if counts[n.lower()] == 1 else f"{n}-{hashlib.sha1(str(p).encode()).hexdigest()[:8]}"
            for n, p in zip(names, paths)]


def plan_items(specs: Iterable[str], out_dir) -> list[BatchItem]:
    """Inputs of ``specs`` with their outputs ``out_dir/<name>.npz``."""
    paths = expand_inputs(specs)
    if not paths:
        raise InputError("no inputs given")
    out_dir = Path(out_dir).expanduser().absolute()
    return [BatchItem(str(p), str(out_dir / f"{n}.npz"), n) for p, n in zip(paths, output_names(paths))]
