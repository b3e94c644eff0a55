"""Atomic output: write to a temporary file beside the target, then rename over it.

A crash or a bad input half-way through never leaves a half-written output behind, and the
previous output (if any) stays until the new one is complete.

* Temporary files are named ``.{name}.htd-{pid}-{random}{suffix}`` in the target's folder (a
  name too long for the 255-byte limit is cut and given a hash, so every valid target name has
  a valid temporary).
  One left by a killed writer (SIGKILL, power loss) is removed by the next write to the same
  target once its process no longer runs (or it is older than a day):
  :func:`remove_stale_temporaries`. Nothing else is ever removed: not a file of another naming,
  not a live writer's temporary. (The PID is checked on this machine: on a file system shared by
  several machines a temporary of a live writer elsewhere is only safe for a day.)
* The written file gets the mode of the file it replaces, or for a new file the mode
  ``open()`` would give it (0666 minus the umask), not ``mkstemp``'s 0600.
* Errors (:class:`~htd_refine.core.errors.OutputError`, exit code 2 on the command line)
  name the target path, never the temporary file.
* :func:`check_output_path` checks a target before any work starts (see there).
"""
from __future__ import annotations

import contextlib
import json
import os
import re
import secrets
import threading
import time
from pathlib import Path
from typing import Iterable, Iterator, Optional, Union

import numpy as np

from ..core.errors import OutputError

#: a temporary of a writer that is still running is never touched; one older than this is stale anyway
STALE_AFTER_S = 24 * 3600.0


def _umask() -> int:
    """The process umask, read without changing it where Linux allows (else set and restored at once)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


#: the longest file name most file systems take (ext4, xfs, btrfs, tmpfs, APFS, NTFS)
NAME_MAX = 255
#: bytes of a temporary's name beside the target's (".", ".htd-", a 10-digit pid, "-", 8 hex, a suffix of 8)
_TEMP_EXTRA = 1 + 5 + 10 + 1 + 8 + 8


def _temp_stem(name: str) -> str:
    """``name``, or (when a temporary's name would pass :data:`NAME_MAX` bytes) its cut start + ``~`` + a hash."""
    b = name.encode("utf-8", "surrogateescape")
    room = NAME_MAX - _TEMP_EXTRA
    if len(b) <= room:
        return name
    import hashlib

    head = b[:room - 9].decode("utf-8", "ignore")  # whole characters only
    return f"{head}~{hashlib.sha1(b).hexdigest()[:8]}"


def temp_name(name: str, suffix: str = ".tmp") -> str:
    """A fresh temporary's file name for target file name ``name`` (see the module docstring)."""
    return f".{_temp_stem(name)}.htd-{os.getpid()}-{secrets.token_hex(4)}{suffix[:8]}"


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    except OSError:
        return False
    return True


def remove_stale_temporaries(path: Union[str, Path], pids: Optional[Iterable[int]] = None) -> list[Path]:
    """Remove temporaries of our own naming for ``path`` whose writer is provably gone; returns what was removed.

    Provably gone: written by a process that no longer runs (on this machine), or older than
    :data:`STALE_AFTER_S`. ``pids``: instead, only the temporaries of these writers, which the
    caller knows are gone or going (a batch worker it has reaped; a process about to exit).
    """
    path = Path(path)
    return remove_stale_temporaries_in(path.parent if str(path.parent) else Path("."), [path.name], pids)


def remove_stale_temporaries_in(folder: Union[str, Path], names: Iterable[str],
                                pids: Optional[Iterable[int]] = None) -> list[Path]:
    """:func:`remove_stale_temporaries` for many target ``names`` in one ``folder``, with one scan of it."""
    by_stem = {_temp_stem(n) for n in names}
    if not by_stem:
        return []
    pat = re.compile(r"^\.(.+)\.htd-(\d+)-[0-9a-f]{8}(\..*)?$")
    only = None if pids is None else {int(p) for p in pids}
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    now = time.time()
    for e in entries:
        m = pat.match(e.name)
        if not m or m.group(1) not in by_stem:
            continue
        pid = int(m.group(2))
        if only is not None and pid not in only:
            continue
        try:
            if not e.is_file(follow_symlinks=False):
                continue
            old = now - e.stat(follow_symlinks=False).st_mtime > STALE_AFTER_S
            gone = only is not None or not _pid_alive(pid) or old
            if gone:
                os.unlink(e.path)
                removed.append(Path(e.path))
        except OSError:
            pass
    return removed


def _describe_os_error(e: OSError) -> str:
    return e.strerror or e.__class__.__name__


_GROUP = threading.local()


@contextlib.contextmanager
def atomic_group() -> Iterator[None]:
    """Outputs written inside (by :func:`atomic_path` and the ``save_*`` functions) replace their targets together
    when the block ends, and none does if it fails: with ``--report`` on a full disk, ``-o`` is not written either.
    Nested groups join the outermost one."""
    if getattr(_GROUP, "pending", None) is not None:
        yield
        return
    pending: list[tuple[Path, Path]] = []
    _GROUP.pending = pending
    try:
        yield
        _GROUP.pending = None
        for tmp, path in pending:
            try:
                os.replace(tmp, path)
            except OSError as e:
                raise OutputError(f"{path}: cannot write ({_describe_os_error(e)})") from None
    finally:
        _GROUP.pending = None
        for tmp, _ in pending:
            if os.path.lexists(tmp):
                with contextlib.suppress(OSError):
                    os.unlink(tmp)


@contextlib.contextmanager
def atomic_path(path: Union[str, Path], suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path in the target's folder; on success rename it to ``path`` (at the end of the
    enclosing :func:`atomic_group`, if any).

    The temporary is removed on any error; an :class:`OSError` becomes an
    :class:`~htd_refine.core.errors.OutputError` naming ``path``, never the temporary.
    """
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{path}: is a folder; give a file name")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"{path}: cannot create its folder ({_describe_os_error(e)})") from None
    remove_stale_temporaries(path)
    for attempt in range(8):
        tmp = path.parent / temp_name(path.name, suffix or ".tmp")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            os.close(fd)
            break
        except FileExistsError:  # 32 random bits: another name
            if attempt == 7:
                raise OutputError(f"{path}: cannot write here (no free temporary name)") from None
        except OSError as e:
            raise OutputError(f"{path}: cannot write here ({_describe_os_error(e)})") from None
    group = getattr(_GROUP, "pending", None)
    keep = False
    try:
        try:
            yield tmp
            try:
                mode = os.stat(path).st_mode & 0o7777
            except OSError:
                mode = 0o666 & ~_umask()
            os.chmod(tmp, mode)
            if group is not None:  # renamed with the others when the group ends
                group.append((tmp, path))
                keep = True
            else:
                os.replace(tmp, path)
        except OSError as e:
            raise OutputError(f"{path}: cannot write ({_describe_os_error(e)})") from None
    finally:
        if not keep and os.path.lexists(tmp):
            try:
                os.unlink(tmp)
            except OSError:
                pass


def save_npz(path: Union[str, Path], **arrays) -> Path:
    """``np.savez`` atomically (suffix kept as ``.npz`` so NumPy adds nothing)."""
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez(tmp, **arrays)
    return Path(path)


def _finite_json(o):
    """NaN/Inf (not JSON) become null, recursively, so that every JSON we write is strict JSON."""
    if isinstance(o, float) or isinstance(o, np.floating):
        return float(o) if np.isfinite(o) else None
    if isinstance(o, dict):
        return {k: _finite_json(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite_json(v) for v in o]
    if isinstance(o, np.ndarray):
        return _finite_json(o.tolist())
    return o


def save_json(path: Union[str, Path], obj) -> Path:
    """JSON atomically; NaN/Inf are written as null (strict JSON, never a non-finite number)."""
    text = json.dumps(_finite_json(obj), indent=2, default=_json_default, allow_nan=False)
    with atomic_path(path, suffix=".json") as tmp:
        tmp.write_text(text + "\n")
    return Path(path)


def save_text(path: Union[str, Path], text: str) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


# ---------------------------------------------------------------------------------------
# Checks before the work starts
# ---------------------------------------------------------------------------------------
def _same_file(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return os.path.abspath(a) == os.path.abspath(b)


def check_output_path(
    path: Union[str, Path], *, flag: str = "-o", inputs: Iterable = (), outputs: Iterable = (), force: bool = False
) -> Path:
    """Refuse an output path before any work is done; returns it as a :class:`Path`.

    Refused (:class:`~htd_refine.core.errors.OutputError` naming ``flag`` and the path): an
    existing folder; a path under a file; a folder we may not write to (or create); a path
    equal to one of ``inputs`` (files this command reads; ``force=True`` allows it, the
    input is then replaced only after it has been read in full) or to another output
    of the same command (``outputs``: ``(flag, path)`` pairs, never allowed).
    """
    p = Path(path)
    if str(path) == "":
        raise OutputError(f"{flag}: empty output path")
    if len(p.name.encode("utf-8", "surrogateescape")) > NAME_MAX:
        raise OutputError(
            f"{flag} {p}: the file name is {len(p.name.encode('utf-8', 'surrogateescape'))} bytes; "
            f"a file name may have at most {NAME_MAX}"
        )
    if p.is_dir():
        raise OutputError(f"{flag} {p}: is a folder; give a file name")
    if p.exists() and not p.is_file():
        # an atomic write renames over its target: as root that would replace a device node
        # such as /dev/null with a regular file, or a FIFO someone reads
        raise OutputError(f"{flag} {p}: is not a regular file (a device, FIFO or socket); give a file name")
    for other_flag, other in outputs:
        if other is not None and _same_file(p, Path(other)):
            raise OutputError(f"{flag} {p}: is also the {other_flag} output of this command; give two different files")
    if not force:
        for q in inputs:
            if q is not None and _same_file(p, Path(q)):
                raise OutputError(
                    f"{flag} {p}: is an input of this command and would be overwritten (pass --force to replace it)"
                )
    # the nearest existing ancestor must be a folder we can write into (we create the rest)
    anc = p.parent if str(p.parent) else Path(".")
    while not anc.exists():
        if anc.parent == anc:
            break
        anc = anc.parent
    if not anc.is_dir():
        raise OutputError(f"{flag} {p}: {anc} is a file, not a folder")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise OutputError(f"{flag} {p}: folder {anc} is not writable")
    # access() says yes to root on read-only or virtual file systems: try it (a probe file, removed at once)
    probe = anc / temp_name(p.name, ".probe")
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise OutputError(f"{flag} {p}: folder {anc} is not writable ({_describe_os_error(e)})") from None
    return p


#: the argparse destinations through which a command reads files: an output equal to any of them is refused
#: (:func:`check_outputs`). Keywords that are not paths (``--cues auto``, ``--video auto``) are skipped.
INPUT_OPTIONS = (
    "input",
    "inputs",
    "refined",
    "init",
    "gt",
    "pred",
    "template",
    "model",
    "pva_model",
    "resume",
    "cues",
    "camera",
    "video",
    "boxes",
    "body_model",
    "coco_regressor",
    "manifest",
    "lists",
    "blender",
)
_KEYWORDS = ("", "auto", "pva", "none", "all")


def command_inputs(args, extra: Iterable = ()) -> list[Path]:
    """Every file a command reads, from its parsed options (:data:`INPUT_OPTIONS`) and ``extra``.

    The positional ``input`` (every entry of ``inputs``, ``--boxes``) brings its side files (:func:`input_files`).
    """
    out: list[Path] = []
    for name in INPUT_OPTIONS:
        v = getattr(args, name, None)
        for item in v if isinstance(v, (list, tuple)) else [v]:
            if item is None or not isinstance(item, (str, os.PathLike)) or str(item).strip().lower() in _KEYWORDS:
                continue
            out += input_files(item) if name in ("input", "inputs", "boxes") else [Path(item)]
    return out + [Path(p) for p in extra if p is not None]


def check_outputs(args, outputs: Iterable, *, extra_inputs: Iterable = (), force: "bool | None" = None) -> list[Path]:
    """The one output rule of every command: each ``(flag, path)`` in ``outputs`` (``None`` paths skipped) must be
    a writable file (:func:`check_output_path`), different from every other output and from every input of the
    command (:func:`command_inputs` of ``args`` plus ``extra_inputs``: the model, the template, the manifest, the
    cues, the camera, the video...). ``force`` (default: ``args.force`` where the command has it) allows replacing
    an input, never another output. Returns the checked paths."""
    outputs = [(f, p) for f, p in outputs if p is not None]
    inputs = command_inputs(args, extra_inputs)
    force = bool(getattr(args, "force", False)) if force is None else force
    done = []
    for i, (flag, path) in enumerate(outputs):
        done.append(check_output_path(path, flag=flag, inputs=inputs, outputs=outputs[:i], force=force))
    return done


def input_files(path: Union[str, Path, None]) -> list[Path]:
    """The files a reader may read for ``path`` (the path itself and the side files found beside it).

    For a folder: the known HMR output and side-file names in it (``hmr4d_results.pt``,
    ``wham_output.pkl``, ``tracking_results.pth``, ``camera.npy``, ``preprocess*``, ``hps/*``,
    ``smpl/*.npz``, ``*.npz``). Used to refuse an output that would overwrite an input.
    """
    if path is None:
        return []
    p = Path(path)
    folder = p if p.is_dir() else p.parent
    names = [
        "hmr4d_results.pt",
        "0_input_video.mp4",
        "wham_output.pkl",
        "tracking_results.pth",
        "camera.npy",
        "preprocess_vitpose.pt",
        "preprocess_bbx.pt",
        "preprocess/vitpose.pt",
        "preprocess/bbx.pt",
    ]
    out = [p] + [folder / n for n in names]
    for sub in ("hps", "smpl"):
        if (folder / sub).is_dir():
            out += sorted((folder / sub).glob("*"))
    if p.is_dir():
        out += sorted(p.glob("*.npz"))
    return out


__all__ = [
    "atomic_path",
    "atomic_group",
    "save_npz",
    "save_json",
    "save_text",
    "remove_stale_temporaries",
    "remove_stale_temporaries_in",
    "check_output_path",
    "check_outputs",
    "command_inputs",
    "input_files",
    "temp_name",
    "INPUT_OPTIONS",
    "STALE_AFTER_S",
    "NAME_MAX",
]
