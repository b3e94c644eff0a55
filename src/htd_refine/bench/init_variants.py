"""Simulated inits at other noise levels, for checking a rule on inits it was never read off (issue 27).

``"gvhmr*1.5"`` is the GVHMR-like preset (:data:`htd_refine.bench.simulate.MODELS`) with every *per-frame*
("white") error — joint rotations, root orientation, root depth and lateral noise, the camera estimate's
per-frame rotation and centre noise — times 1.5; the slow biases and drifts are the preset's. Why only the white
part: it is what sets an init's jitter and high-passed acceleration (``cues.gate.init_roughness``), the property
the cue gates read. A variant draws its noise from its parent's generator (``bench.task.rng_for`` with the
parent's init code), so ``gvhmr*1.5`` is the very same draw as ``gvhmr`` at 1.5× the amplitude: a controlled
comparison of noise levels on one seed, and another seed for other draws.
"""
from __future__ import annotations

from dataclasses import fields, replace

#: Per-frame error fields of the presets (``CameraSpaceErrors``, ``GvhmrLikeErrors``, ``CameraEstimateErrors``).
WHITE_FIELDS = ("pose_white_deg", "orient_white_deg", "depth_white_m", "lateral_white_m", "rot_white_deg",
                "trans_white_m")


def parse_variant(name: str) -> tuple[str, float]:
    """``"tram*0.7"`` -> ("tram", 0.7); a plain preset name -> (name, 1.0). ValueError on a bad factor."""
    base, sep, k = name.partition("*")
    if not sep:
        return name, 1.0
    try:
        f = float(k)
    except ValueError:
        raise ValueError(f"init variant {name!r}: the factor after '*' must be a number") from None
    if not f > 0:
        raise ValueError(f"init variant {name!r}: the factor must be > 0")
    return base, f


def scaled_white(model, factor: float):
    """A copy of an error-model dataclass with every :data:`WHITE_FIELDS` entry (and its camera's) × ``factor``."""
    kw = {f.name: getattr(model, f.name) * factor for f in fields(model) if f.name in WHITE_FIELDS}
    if hasattr(model, "camera"):
        kw["camera"] = scaled_white(model.camera, factor)
    if hasattr(model, "name"):
        kw["name"] = f"{model.name}*{factor:g}"
    return replace(model, **kw)


def register_init_variants(names) -> list[str]:
    """Make each ``"preset*k"`` of ``names`` a benchmark init (``BenchConfig.inits``); returns ``names``.

    Adds it to :data:`htd_refine.bench.simulate.MODELS` and to the inits ``BenchConfig.validate`` knows, and gives
    it its parent's random-stream code in :mod:`htd_refine.bench.task` (so it is the parent's draw, scaled). Plain
    preset names pass through."""
    from . import runner, task
    from .simulate import MODELS

    out = []
    for name in names:
        base, f = parse_variant(name)
        if base not in MODELS or base not in task._INIT_CODE:
            raise ValueError(f"init variant {name!r}: unknown preset {base!r} (known: {', '.join(task._INIT_CODE)})")
        if f != 1.0 or name != base:
            MODELS[name] = lambda _b=base, _f=f, **kw: scaled_white(MODELS[_b](**kw), _f)
            task._INIT_CODE[name] = task._INIT_CODE[base]
            if name not in runner.INITS:  # BenchConfig.validate reads the module's tuple at call time
                runner.INITS = runner.INITS + (name,)
        out.append(name)
    return out


__all__ = ["WHITE_FIELDS", "parse_variant", "scaled_white", "register_init_variants"]
