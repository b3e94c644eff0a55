"""The ``--device`` option, checked before any work starts."""
from __future__ import annotations

from .errors import InputError


def check_device(spec: str, flag: str = "--device") -> str:
    """A torch device string that parses and exists here (cpu, cuda, cuda:N, mps); else :class:`InputError`."""
    import torch

    try:
        dev = torch.device(str(spec))
    except (RuntimeError, TypeError, ValueError):
        raise InputError(f"{flag} {spec!r}: not a torch device (use cpu, cuda, cuda:N or mps)") from None
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            if torch.version.cuda is None:  # a CPU-only build: say what to do, not only why
                raise InputError(f"{flag} {spec!r}: this torch ({torch.__version__}) is a CPU-only build; run with "
                                 f"--device cpu, or install a CUDA build of torch {torch.__version__.split('+')[0]} "
                                 "(the pip command for your CUDA version: https://pytorch.org/get-started/locally/)")
            raise InputError(f"{flag} {spec!r}: torch {torch.__version__} was built with CUDA {torch.version.cuda} but "
                             "finds no usable GPU (driver missing or too old, or CUDA_VISIBLE_DEVICES hides it); "
                             "check nvidia-smi, or run with --device cpu")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise InputError(f"{flag} {spec!r}: there are only {torch.cuda.device_count()} CUDA device(s)")
    elif dev.type == "mps":
        if not (getattr(torch.backends, "mps", None) and torch.backends.mps.is_available()):
            raise InputError(f"{flag} {spec!r}: no MPS device is available here")
    elif dev.type != "cpu":
        raise InputError(f"{flag} {spec!r}: device type {dev.type!r} is not supported (use cpu, cuda, cuda:N or mps)")
    return str(dev)
