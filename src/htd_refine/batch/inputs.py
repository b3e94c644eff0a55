"""Which inputs a batch holds and what each output is called.

A spec is a path (file or folder, any format ``refine`` reads), a glob or ``@list.txt``:

* **A path that exists is always that path**, whatever characters it holds (``walk[1].npz`` is
  the file ``walk[1].npz``, never the pattern that matches ``walk1.npz``).
* **A glob** (``*``, ``?``, ``[...]``; ``**`` recurses) is expanded only when no file or folder
  has the spec's own name; escape a special character in brackets (``[[]``, ``[*]``, ``[?]``)
  to match it literally. ``glob=False`` (``batch --no-glob``) turns patterns off: every spec is
  a literal path. A pattern that matches nothing is an error.
* **``@list.txt``**: one spec per line, taken as written (only the line end is removed, so a
  name may start or end with spaces); blank lines and lines starting with ``#`` are skipped;
  relative lines are relative to the list file's folder. The list must be a regular file of at
  most :data:`MAX_LIST_BYTES` (checked before it is read: ``@/dev/zero`` or a FIFO is refused).

Inputs are de-duplicated by file identity (device and inode, so ``./a.npz``, a symbolic link to
it and a hard link are one input) and by what a folder stands for (``run1/`` and
``run1/hmr4d_results.pt`` are one GVHMR input); each duplicate gives a note, and the first-seen
order is kept.

Output names come from the input: the file's stem (a folder's name), prefixed by as many parent
folders as it takes to be unique among the batch's inputs (``a/run1/hmr4d_results.pt`` and
``b/run1/hmr4d_results.pt`` → ``a__run1__hmr4d_results.npz`` and ``b__run1__hmr4d_results.npz``).
Two inputs in one folder with one stem keep their extension (``walk_npz``, ``walk_pkl``).
Generic file names that HMR methods write in every output folder always carry their folder.
A name longer than a file name may be (255 bytes) is cut and given a hash of the input's path.
The naming depends only on the set of inputs, so a rerun with the same inputs finds its outputs.
"""
from __future__ import annotations

import glob as globmod
import hashlib
import os
import re
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Optional, Sequence

from ..core.errors import InputError

GENERIC_STEMS = {"hmr4d_results", "wham_output", "camera", "results", "output", "smpl", "refined"}
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")
#: The largest ``@list`` file read (about 100,000 paths of 160 characters).
MAX_LIST_BYTES = 16 * 1024 * 1024
#: Bytes an output's stem may have: ``<stem>.npz`` within a 255-byte file name.
MAX_STEM_BYTES = 255 - len(".npz")
#: The file a folder input stands for, when the folder is of that format (GVHMR, WHAM, TRAM).
_FOLDER_MAIN = ("hmr4d_results.pt", "wham_output.pkl", "camera.npy")


@dataclass(frozen=True)
class BatchItem:
    """One input of a batch: ``input`` as given (resolved to an absolute path) and its ``output`` npz."""

    input: str
    output: str
    name: str


@dataclass
class Expanded:
    """What the specs expand to: the input ``paths``, the ``lists`` read and the ``notes`` (duplicates)."""

    paths: list = field(default_factory=list)
    lists: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    _ids: Optional[dict] = None

    def identities(self) -> dict:
        """:func:`input_identities` of these inputs and lists (computed once, when first asked)."""
        if self._ids is None:
            self._ids = input_identities(self.paths, self.lists)
        return self._ids


def _has_magic(s: str) -> bool:
    return any(c in s for c in "*?[")


def _identity(p: Path):
    """What an input path stands for: (device, inode) of its file (a folder's main file), else the path."""
    try:
        if p.is_dir():
            for n in _FOLDER_MAIN:
                if (p / n).is_file():
                    p = p / n
                    break
        st = p.stat()
        return (st.st_dev, st.st_ino)
    except OSError:
        return str(p)


def read_list_file(lst: Path) -> list[str]:
    """The spec lines of an ``@list`` file (see the module docstring); :class:`InputError` for a bad list."""
    try:
        st = lst.stat()
    except FileNotFoundError:
        raise InputError(f"@{lst}: no such input list") from None
    except OSError as e:
        raise InputError(f"@{lst}: cannot read the input list ({e.strerror or e.__class__.__name__})") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(f"@{lst}: is a folder, not an input list (give the folder itself, without @)")
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"@{lst}: not a regular file (a device, FIFO or socket); an input list must be a text file")
    if st.st_size > MAX_LIST_BYTES:
        raise InputError(f"@{lst}: the input list is {st.st_size / 2**20:.1f} MiB, more than the "
                         f"{MAX_LIST_BYTES // 2**20} MiB a list may have")
    try:
        with open(lst, "rb") as f:
            raw = f.read(MAX_LIST_BYTES + 1)  # a file that grows (or lies about its size) is still bounded
    except OSError as e:
        raise InputError(f"@{lst}: cannot read the input list ({e.strerror or e.__class__.__name__})") from None
    if len(raw) > MAX_LIST_BYTES:
        raise InputError(f"@{lst}: the input list is longer than the {MAX_LIST_BYTES // 2**20} MiB a list may have")
    if b"\0" in raw:
        raise InputError(f"@{lst}: not a text file (it holds NUL bytes); an input list has one path per line")
    text = raw.decode("utf-8", "surrogateescape")  # any bytes a file name may hold
    if text.startswith("\ufeff"):
        text = text[1:]
    out = []
    for line in text.split("\n"):
        if line.endswith("\r"):
            line = line[:-1]
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        out.append(line)
    return out


def expand(specs: Iterable[str], glob: bool = True) -> Expanded:
    """Input paths of ``specs`` (see the module docstring), the list files read and notes on duplicates.

    Nonexistent plain paths are kept (their row will say "no such file"); a list file that cannot
    be read or a glob that matches nothing is an :class:`InputError`.
    """
    res = Expanded()
    seen: dict = {}

    def add(p: Path):
        p = p.expanduser().absolute()
        key = _identity(p)
        if key in seen:
            res.notes.append(f"{p}: the same input as {seen[key]} (given twice); refined once")
            return
        seen[key] = p
        res.paths.append(p)

    def walk(specs, depth):
        for spec in specs:
            spec = os.fspath(spec)
            if spec.startswith("@"):
                lst = Path(spec[1:]).expanduser()
                if depth > 4:
                    raise InputError(f"@{lst}: input lists nested more than 5 deep")
                res.lists.append(lst.absolute())
                sub = []
                for line in read_list_file(lst):
                    if not line.startswith("@") and not Path(line).expanduser().is_absolute():
                        line = str(lst.parent / line)
                    elif line.startswith("@") and not Path(line[1:]).expanduser().is_absolute():
                        line = "@" + str(lst.parent / line[1:])
                    sub.append(line)
                walk(sub, depth + 1)
            elif glob and _has_magic(spec) and not os.path.lexists(os.path.expanduser(spec)):
                hits = sorted(globmod.glob(os.path.expanduser(spec), recursive=True))
                if not hits:
                    raise InputError(f"{spec}: the pattern matches no file or folder (a name with *, ? or [ "
                                     "that is not a pattern: pass --no-glob, or escape them as [*], [?], [[])")
                for h in hits:
                    add(Path(h))
            else:
                add(Path(spec))

    walk(list(specs), 0)
    return res


def expand_inputs(specs: Iterable[str], glob: bool = True) -> list[Path]:
    """Absolute input paths of ``specs`` (see :func:`expand`)."""
    return expand(specs, glob=glob).paths


def _leaf(p: Path) -> str:
    return p.name if p.is_dir() or not p.suffix else p.stem


def _fit(name: str, path: Path) -> str:
    """``name`` cut to :data:`MAX_STEM_BYTES` bytes (whole characters) plus a hash of ``path`` when longer."""
    b = name.encode("utf-8", "surrogateescape")
    if len(b) <= MAX_STEM_BYTES:
        return name
    head = b[:MAX_STEM_BYTES - 9].decode("utf-8", "ignore")
    return f"{head}-{hashlib.sha1(os.fsencode(str(path))).hexdigest()[:8]}"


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
        return _fit("__".join(reversed(parts[i][:depth[i]])), paths[i])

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
    return [
        n
        if counts[n.lower()] == 1
        else f"{_fit(n, p)[: MAX_STEM_BYTES - 9]}-{hashlib.sha1(str(p).encode()).hexdigest()[:8]}"
        for n, p in zip(names, paths)
    ]


def input_identities(paths: Sequence[Path], lists: Sequence[Path] = ()) -> dict:
    """(device, inode) → path of every file the batch reads: the inputs, their side files, the lists."""
    from ..io.atomic import input_files

    ids: dict = {}
    for p in list(lists) + [f for q in paths for f in input_files(q)]:
        try:
            st = os.stat(p)
        except OSError:
            continue
        if stat.S_ISREG(st.st_mode):
            ids.setdefault((st.st_dev, st.st_ino), Path(p))
    return ids


def plan_items(
    specs: Iterable[str], out_dir, glob: bool = True, expanded: Optional[Expanded] = None
) -> list[BatchItem]:
    """Inputs of ``specs`` with their outputs ``out_dir/<name>.npz``.

    :class:`~htd_refine.core.errors.OutputError` when an output would replace a file the batch
    reads (an input, a side file of one, a list file): nothing is refined then.
    """
    from ..core.errors import OutputError

    ex = expanded if expanded is not None else expand(specs, glob=glob)
    paths = ex.paths
    if not paths:
        raise InputError("no inputs given")
    out_dir = Path(out_dir).expanduser().absolute()
    items = [BatchItem(str(p), str(out_dir / f"{n}.npz"), n) for p, n in zip(paths, output_names(paths))]
    for it in items:
        try:
            st = os.stat(it.output)
        except OSError:
            continue  # an output that does not exist yet replaces nothing
        hit = ex.identities().get((st.st_dev, st.st_ino))
        if hit is not None:
            raise OutputError(
                f"-o {out_dir}: the output {it.output} of input {it.input} is also a file this batch "
                f"reads ({hit}) and would be overwritten; give another output folder"
            )
    return items
