"""The Ray backend: one Ray task per input.

``address`` "local" starts a private local Ray instance (or uses the one this process already
initialised); anything else is passed to ``ray.init(address=...)`` to join an existing cluster
(``auto``, ``ray://host:10001``, ``host:6379``). Each task asks for ``num_cpus`` CPUs (and
``num_gpus`` GPUs); Ray re-runs a task whose worker died up to ``retries`` times
(``max_retries``: system failures only; a bad input is a normal row with status ``error``).

Every node must be able to read the inputs and write the output folder at the same absolute
paths (a shared file system): tasks write their outputs themselves, atomically, and send back
only the manifest row.
"""
from __future__ import annotations

import os
from typing import Callable, Optional

INSTALL_HINT = 'Ray is not installed; install the extra with: pip install -e ".[ray]"  (or pip install "ray>=2.9")'


def ray_available() -> bool:
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def _task(task: dict) -> dict:
    import torch

    torch.set_num_threads(1)
    from .item import run_item

    return run_item(task)


def run_ray(tasks: list, on_row: Callable[[dict], None], address: Optional[str] = "local", num_cpus: float = 1.0,
            num_gpus: float = 0.0, retries: int = 2, local_cpus: Optional[int] = None, on_start=None) -> None:
    """Run ``tasks`` as Ray tasks; ``on_row`` gets each row as it finishes (in the driver)."""
    import ray

    started_here = False
    if not ray.is_initialized():
        kw = dict(include_dashboard=False, log_to_driver=False, configure_logging=False)
        if address in (None, "local"):
            kw.update(address="local", num_cpus=local_cpus)
            # Workers must import this package the way the driver does (an editable or site install).
        else:
            kw.update(address=address)
        # CUBLAS/OMP threads: one per task, like the local pool
        kw["runtime_env"] = {"env_vars": {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                                          **({"HTD_REFINE_BATCH_CRASH": os.environ["HTD_REFINE_BATCH_CRASH"]}
                                             if "HTD_REFINE_BATCH_CRASH" in os.environ else {})}}
        ray.init(**kw)
        started_here = True
    remote = ray.remote(num_cpus=num_cpus, num_gpus=num_gpus, max_retries=retries)(_task)
    refs = {}
    try:
        for t in tasks:
            refs[remote.remote(dict(t, attempt=1))] = t
            if on_start:
                on_start(t)
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1)
            for ref in done:
                t = refs.pop(ref)
                try:
                    row = ray.get(ref)
                except ray.exceptions.RayError as e:  # the worker died more than `retries` times, or Ray failed
                    from ..io.atomic import remove_stale_temporaries

                    remove_stale_temporaries(t["output"])  # only a dead writer's (the PID rule of io.atomic)
                    row = {"input": t["input"], "output": t["output"], "status": "error", "attempts": retries + 1,
                           "seconds": None, "error": f"Ray task failed: {e.__class__.__name__}: "
                                                     f"{' '.join(str(e).split())[:300]}"}
                on_row(row)
    except BaseException:
        from ..io.atomic import remove_stale_temporaries

        for ref, t in refs.items():
            try:
                ray.cancel(ref, force=True)
            except Exception:
                pass
        for t in refs.values():
            remove_stale_temporaries(t["output"])
        raise
    finally:
        if started_here:
            ray.shutdown()
