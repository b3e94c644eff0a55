"""Train PVA-Net (keypoint encoder) on windows from any *window source*.

A window source is any object with

* ``batch(step) -> dict[str, Tensor]``: the training batch of optimizer step ``step``
  (keys ``kp_feat``, ``kp_conf``, ``valid``, ``kp2d``, ``kp2d_weight``, ``vel``, ``acc`` and,
  for a model with the second input stream, ``init_feat``; see :mod:`.pva.encoders`), a pure
  function of ``step`` so that ``--resume`` continues exactly;
* ``windows(n, stream) -> list[dict]``: ``n`` NumPy windows of a separate stream (target
  statistics);
* optionally ``describe() -> dict`` (provenance stored in the model), ``init_feat_dim``, and
  ``refresh() -> int`` (called at each checkpoint; a source may grow, e.g. while a cache job
  adds clips; a resumed run then reproduces its batches only if the source is complete).

This package does not make windows: :class:`htd_refine.bench.pva_data.FilmBank` (motion capture
filmed by virtual cameras) is the one the project ships, built by ``htd-refine train-pva``.
A resumable checkpoint needs only the model, optimizer, scheduler, step and torch RNG (dropout)
states.

Two files come out:

* the training checkpoint (``<out>.ckpt.pt`` unless given): ``{"format": CKPT_FORMAT,
  "model": ..., "optimizer": ..., "scheduler": ..., "step", "torch_rng", "config", "extra"}``,
  rewritten atomically every ``ckpt_every`` steps; readable with ``weights_only=True``.
* the model (``out``): :func:`htd_refine.cues.pva.save_model` with target statistics in the
  weights and, in ``extra``, the PCE reference ranges (0.1/99.9 percentiles of the training
  GT per component, m/s and m/s²), the window length, training fps, data provenance, steps,
  seed, command, and the throughput (windows/s of the network alone, and of data + network).
"""
from __future__ import annotations

import dataclasses
import math
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence

import numpy as np
import torch

from ..core.errors import InputError
from ..metrics.pce import pce_range
from .pva import PVALossConfig, PVANet, PVANetConfig, make_optimizer, pva_losses, save_model, train_step

CKPT_FORMAT = "htd_refine.pva-train/1"
#: Training folders: all the shared motion capture except the validation subset.
DEFAULT_TRAIN_SUBSETS = ("bandai_namco_1", "bandai_namco_2", "deepmimic", "ase")
DEFAULT_VAL_SUBSETS = ("cmu_131_bvh",)
#: Seed offsets of the separate streams (statistics, validation) so they never equal training batches.
STATS_STREAM, VAL_STREAM = 1_000_003, 2_000_003


@dataclass
class TrainConfig:
    """Everything that defines a training run (plain types: stored in the checkpoint)."""

    steps: int = 3600
    batch: int = 8
    window: int = 96
    width: int = 96
    blocks: int = 8
    heads: int = 3
    seed: int = 0
    lr: float = 6e-4
    alpha_h: float = 300.0  # box-normalized keypoints: 1 px ≈ 2e-3 units, so MSE needs a large weight
    alpha_tgm: float = 300.0
    alpha_v: float = 1.0
    alpha_a: float = 1.0
    stats_windows: int = 256
    val_windows: int = 48
    dropout: float = 0.1
    init_feat_dim: int = 0  # > 0: second input stream (the HMR initialization's joints)
    dyn_base: str = "none"  # "init": vel/acc heads correct the init's smoothed dynamics
    schedule: str = "cosine"  # "cosine" (warm-up + cosine to 2 %) or "step" (halve at 40/60/80 %)
    fps: float = 30.0  # the rate the windows are sampled at (inference resamples to it)
    cam_feat_dim: int = 0  # > 0: the camera stream (issue 27)
    dyn_frame: str = "camera"  # "stabilised": targets with the camera's own motion removed
    uncertainty: bool = False  # per joint-frame log-std heads (Gaussian NLL, detached mean)
    init_from: str = ""  # a model file whose weights start this run (fine-tuning); new modules start neutral

    def model_config(self) -> PVANetConfig:
        return PVANetConfig(encoder="keypoint", d_model=self.width, n_blocks=self.blocks, n_heads=self.heads,
                            dropout=self.dropout, kp_hidden=2 * self.width, dyn_dim=self.width,
                            dyn_heads=self.heads, dyn_blocks=2, init_feat_dim=self.init_feat_dim,
                            dyn_base=self.dyn_base, cam_feat_dim=self.cam_feat_dim, dyn_frame=self.dyn_frame,
                            uncertainty=self.uncertainty)

    def loss_config(self) -> PVALossConfig:
        return PVALossConfig(alpha_h=self.alpha_h, alpha_v=self.alpha_v, alpha_a=self.alpha_a, alpha_tgm=self.alpha_tgm)


@dataclass
class TrainResult:
    step: int
    model_path: Path
    ckpt_path: Path
    last_terms: dict = field(default_factory=dict)
    val: dict = field(default_factory=dict)


def _collate(windows: Sequence[dict], keys: Sequence[str]) -> dict[str, torch.Tensor]:
    return {k: torch.from_numpy(np.stack([w[k] for w in windows])) for k in keys if k in windows[0]}


TRAIN_KEYS = ("kp_feat", "kp_conf", "valid", "kp2d", "kp2d_weight", "vel", "acc", "init_feat", "cam_feat")
#: Modules a fine-tune may add to its parent model (they start neutral: zero last layers).
NEW_MODULE_PREFIXES = ("encoder.cam_mlp.", "vel_head.unc.", "acc_head.unc.")


def init_from_parent(model: PVANet, path) -> dict:
    """Load the weights (and target statistics) of the model file ``path`` into ``model``.

    Every parameter of the parent must fit; the only ones allowed to be missing from it are the
    new modules of :data:`NEW_MODULE_PREFIXES`, which start neutral, so ``model`` computes exactly
    the parent's function at step 0. Returns the parent's ``extra``."""
    from .pva import load_model

    parent, pextra = load_model(path)
    pc, mc = parent.config.to_dict(), model.config.to_dict()
    for k in ("cam_feat_dim", "dyn_frame", "uncertainty"):
        pc.pop(k, None), mc.pop(k, None)
    pc.pop("dropout", None), mc.pop("dropout", None)
    if pc != mc:
        raise InputError(
            f"{path}: --init-from model's architecture differs: "
            + ", ".join(f"{k} {pc.get(k)} vs {mc.get(k)}" for k in sorted(set(pc) | set(mc)) if pc.get(k) != mc.get(k))
        )
    res = model.load_state_dict(parent.state_dict(), strict=False)
    bad = [k for k in res.missing_keys if not k.startswith(NEW_MODULE_PREFIXES)] + list(res.unexpected_keys)
    if bad:
        raise InputError(f"{path}: --init-from weights do not fit: {bad[:5]}")
    return pextra


def fit_statistics(model: PVANet, source, n: int) -> dict:
    """Fit the model's TargetStats on ``n`` windows of a separate stream; return PCE ranges."""
    wins = source.windows(n, STATS_STREAM)
    v = np.concatenate([w["vel"][w["valid"]] for w in wins])
    a = np.concatenate([w["acc"][w["valid"]] for w in wins])
    model.stats.fit(torch.from_numpy(v), torch.from_numpy(a))
    return {"vel_range": list(pce_range(v)), "acc_range": list(pce_range(a))}


@torch.no_grad()
def validate(model: PVANet, windows: Sequence[dict], loss_cfg: PVALossConfig, chunk: int = 16) -> dict:
    """Mean loss terms over validation windows (eval mode)."""
    if not windows:
        return {}
    model.eval()
    sums: dict[str, float] = {}
    for i in range(0, len(windows), chunk):
        b = _collate(windows[i : i + chunk], TRAIN_KEYS)
        t = dict(b)
        t["vel"], t["acc"] = model.normalize_targets(b["vel"], b["acc"])
        out = model(b)
        loss, terms = pva_losses(out, t, loss_cfg)
        n = len(windows[i : i + chunk])
        for k, v in {"loss": loss, **terms}.items():
            sums[k] = sums.get(k, 0.0) + float(v) * n
    return {k: v / len(windows) for k, v in sums.items()}


@torch.no_grad()
def uncertainty_reference(model: PVANet, windows: Sequence[dict], chunk: int = 16) -> dict:
    """Per-joint median predicted log std (normalized units) of velocity and acceleration over ``windows``
    (a training stream: the regime mix). :func:`htd_refine.cues.predict.conf_from_logstd` weighs a joint-frame
    by its inverse variance relative to it: a typical joint-frame keeps E_V / E_A's tuned weight (1), one the
    network expects to get wrong less."""
    model.eval()
    lv, la = [], []
    for i in range(0, len(windows), chunk):
        b = _collate(windows[i : i + chunk], TRAIN_KEYS)
        out = model(b)
        if out.vel_logstd is None:
            return {}
        valid = b["valid"].bool()
        lv.append(out.vel_logstd[:, 1:][valid[:, 1:] & valid[:, :-1]])
        la.append(out.acc_logstd[:, 1:-1][valid[:, 2:] & valid[:, 1:-1] & valid[:, :-2]])
    return {
        "logstd_ref_vel": torch.cat(lv).median(0).values.tolist(),
        "logstd_ref_acc": torch.cat(la).median(0).values.tolist(),
    }


def _atomic_torch_save(obj, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(obj, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def save_training_checkpoint(path: Path, model, opt, sched, step: int, cfg: TrainConfig, extra: dict) -> None:
    _atomic_torch_save(
        {
            "format": CKPT_FORMAT,
            "model_config": model.config.to_dict(),
            "model": model.state_dict(),
            "optimizer": opt.state_dict(),
            "scheduler": sched.state_dict(),
            "step": int(step),
            "torch_rng": torch.get_rng_state(),
            "config": dataclasses.asdict(cfg),
            "extra": extra,
        },
        path,
    )


def check_training_checkpoint(path, flag: str = "--resume") -> dict:
    """A ``train-pva`` checkpoint that loads safely and is complete (model, optimizer, scheduler, step, RNG, config);
    returns it. Else an ``InputError`` naming the file, the option and the field."""
    from ..core.errors import InputError
    from ..io.probe import load_torch
    from .pva.checkpoint import FORMAT, _check_weights, _why

    ck = load_torch(path, f"training checkpoint ({flag})")
    what = "PVA-Net training checkpoint"
    if not isinstance(ck, dict) or ck.get("format") != CKPT_FORMAT:
        shipped = isinstance(ck, dict) and ck.get("format") == FORMAT
        raise InputError(
            f"{path}: not a {what} ({flag}; expected field 'format' {CKPT_FORMAT!r})"
            + ("; a shipped model file cannot be resumed" if shipped else "")
        )
    _check_weights(path, flag, ck.get("model_config"), ck.get("model"), what)
    try:
        TrainConfig(**ck["config"])
    except Exception as e:
        raise InputError(f"{path}: not a usable {what} ({flag}): field 'config': {_why(e)}") from None
    step = ck.get("step")
    if isinstance(step, bool) or not isinstance(step, int) or step < 0:
        raise InputError(f"{path}: not a usable {what} ({flag}): field 'step' is {step!r}, expected a count >= 0")
    rng = ck.get("torch_rng")
    if not isinstance(rng, torch.Tensor) or rng.dtype != torch.uint8 or rng.ndim != 1:
        raise InputError(f"{path}: not a usable {what} ({flag}): field 'torch_rng' is not a torch RNG state")
    for k in ("optimizer", "scheduler"):
        if not isinstance(ck.get(k), dict) or (k == "optimizer" and not {"state", "param_groups"} <= set(ck[k])):
            raise InputError(f"{path}: not a usable {what} ({flag}): field {k!r} is not a saved {k} state")
    if not isinstance(ck.get("extra", {}), dict):
        raise InputError(f"{path}: not a usable {what} ({flag}): field 'extra' is not a dict")
    return ck


def load_training_checkpoint(path) -> dict:
    """The checkpoint, checked (:func:`check_training_checkpoint`: ``InputError``
    naming the file and the field when it is not a complete training checkpoint)."""
    return check_training_checkpoint(path, "--resume")


def _resumed_state(resume, cfg: TrainConfig, device: str):
    """(model, optimizer, scheduler, step, info) of a checkpoint to resume, checked against ``cfg``."""
    ck = load_training_checkpoint(resume)
    saved = TrainConfig(**ck["config"])
    if dataclasses.asdict(saved) != dataclasses.asdict(dataclasses.replace(cfg, steps=saved.steps)):
        raise InputError(
            f"{resume}: checkpoint was trained with {saved}, not {cfg}; "
            "resume with the same settings (only --steps may change)"
        )
    if saved.steps != cfg.steps:
        raise InputError(
            f"{resume}: checkpoint plans {saved.steps} steps (the LR schedule depends on it), got {cfg.steps}"
        )
    model = PVANet(PVANetConfig.from_dict(ck["model_config"]))
    model.load_state_dict(ck["model"])
    model.to(device)
    opt, sched = make_optimizer(model, cfg.steps, lr=cfg.lr, schedule=cfg.schedule)
    opt.load_state_dict(ck["optimizer"])
    sched.load_state_dict(ck["scheduler"])
    torch.set_rng_state(ck["torch_rng"])
    step = int(ck["step"])
    info = dict(ck["extra"])
    return model, opt, sched, step, info


def _fresh_state(source, cfg: TrainConfig, extra: Optional[dict], device: str):
    """(model, optimizer, scheduler, step 0, info) of a new run (or a fine-tune of ``cfg.init_from``)."""
    torch.manual_seed(cfg.seed)
    model = PVANet(cfg.model_config())
    if cfg.init_from:
        # Fine-tune: the parent's weights and target statistics (so its normalized outputs keep their meaning)
        pextra = init_from_parent(model, cfg.init_from)
        ranges = {k: pextra[k] for k in ("vel_range", "acc_range") if k in pextra}
        extra = {
            **(extra or {}),
            "parent": {
                "path": str(cfg.init_from),
                "steps": pextra.get("steps"),
                "train_command": pextra.get("train_command"),
            },
        }
    else:
        # Start the keypoint head at "output = input detection" (its residual MLP ends at zero):
        # a randomly initialized residual adds pixels of per-frame noise that takes thousands
        # of steps to unlearn (measured: PCK@10 81 vs 95 for the input after 1000 steps).
        torch.nn.init.zeros_(model.kp_head.mlp[-1].weight)
        torch.nn.init.zeros_(model.kp_head.mlp[-1].bias)
        ranges = fit_statistics(model, source, cfg.stats_windows)
    model.to(device)
    opt, sched = make_optimizer(model, cfg.steps, lr=cfg.lr, schedule=cfg.schedule)
    step = 0
    desc = source.describe() if hasattr(source, "describe") else {}
    info = {
        **(extra or {}),
        **ranges,
        "window": cfg.window,
        "fps": cfg.fps,
        "train_config": dataclasses.asdict(cfg),
        "data": desc,
        "throughput": {},
    }
    return model, opt, sched, step, info


def _checkpoint(
    model,
    opt,
    sched,
    source,
    val_windows,
    loss_cfg,
    cfg: TrainConfig,
    info: dict,
    step: int,
    ckpt: Path,
    timing: tuple,
    ema: dict,
    bar,
    log,
    on_checkpoint,
) -> dict:
    """Validate, write the resumable checkpoint and print one line; returns the validation losses."""
    t0, t_data, t_net, n_steps = timing
    if hasattr(source, "refresh") and step < cfg.steps and source.refresh():  # e.g. clips a cache job finished
        info["data"] = source.describe() if hasattr(source, "describe") else info.get("data")
    val = validate(model, val_windows, loss_cfg)
    info["val_loss"] = val
    info.setdefault("val_history", []).append({"step": step, **{k: round(v, 5) for k, v in val.items()}})
    nw = n_steps * cfg.batch
    info["throughput"] = {
        "windows_per_s_network": round(nw / max(t_net, 1e-9), 1),
        "windows_per_s_total": round(nw / max(t_net + t_data, 1e-9), 1),
        "batch_seconds_data": round(t_data / n_steps, 5),
        "batch_seconds_network": round(t_net / n_steps, 5),
        "steps_measured": n_steps,
        "threads": torch.get_num_threads(),
    }
    save_training_checkpoint(ckpt, model, opt, sched, step, cfg, info)
    tp = info["throughput"]
    msg = (
        f"step {step}/{cfg.steps} {time.perf_counter() - t0:.0f}s lr {sched.get_last_lr()[0]:.2e} "
        f"{tp['windows_per_s_network']} win/s net ({tp['batch_seconds_data'] * 1e3:.1f} ms data/batch) train "
        + " ".join(f"{k}={v:.4g}" for k, v in ema.items())
        + (" | val " + " ".join(f"{k}={v:.4g}" for k, v in val.items()) if val else "")
    )
    if bar is None:
        print(msg, flush=True)
    else:
        bar.write(msg)
    if log is not None:
        log(msg)
    if on_checkpoint is not None:
        on_checkpoint(step, ckpt)
    return val


def train(source, val_windows: Sequence[dict], cfg: TrainConfig, out: Path, ckpt: Optional[Path] = None,
          resume: Optional[Path] = None, ckpt_every: int = 200, extra: Optional[dict] = None, progress: bool = True,
          log=None, device: str = "cpu", stop_after: Optional[int] = None, on_checkpoint=None) -> TrainResult:
    """Train (or resume) on ``source`` (see the module docstring) and write the model to ``out``.

    ``val_windows``: NumPy windows scored every ``ckpt_every`` steps (may be empty).
    ``stop_after``: end this session after that many steps with a checkpoint (to continue
    later with ``resume``); the model file is written only when all ``cfg.steps`` are done.
    ``on_checkpoint(step, ckpt_path)``: called after each checkpoint (e.g. to commit it).
    """
    out = Path(out)
    ckpt = Path(ckpt) if ckpt else out.with_name(out.stem + ".ckpt.pt")
    loss_cfg = cfg.loss_config()
    if cfg.init_feat_dim and getattr(source, "init_feat_dim", cfg.init_feat_dim) != cfg.init_feat_dim:
        raise ValueError(
            f"the window source gives init features of width {source.init_feat_dim}, "
            f"the config wants {cfg.init_feat_dim}"
        )

    if resume is not None:
        model, opt, sched, step, info = _resumed_state(resume, cfg, device)
    else:
        model, opt, sched, step, info = _fresh_state(source, cfg, extra, device)

    bar = None
    progress_lines, last_line = log is None, time.perf_counter()
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.steps, initial=step, desc="train-pva", unit="step", dynamic_ncols=True, file=sys.stderr)
    ema: dict[str, float] = {}
    val: dict = {}
    t0 = time.perf_counter()
    t_data = t_net = 0.0
    n_steps = 0
    end = cfg.steps if stop_after is None else min(cfg.steps, step + stop_after)
    while step < end:
        ta = time.perf_counter()
        batch = source.batch(step)
        tb = time.perf_counter()
        terms = train_step(model, batch, opt, loss_cfg=loss_cfg, scheduler=sched)
        t_data += tb - ta
        t_net += time.perf_counter() - tb
        n_steps += 1
        step += 1
        for k, v in terms.items():
            if math.isfinite(v):
                ema[k] = v if k not in ema else 0.95 * ema[k] + 0.05 * v
        if bar is not None:
            bar.update(1)
            bar.set_postfix({k.replace("L_", ""): f"{v:.3g}" for k, v in ema.items()}, refresh=False)
        elif progress_lines and time.perf_counter() - last_line > 30:  # not a tty: a short line now and then
            last_line = time.perf_counter()
            print(f"train-pva: step {step}/{cfg.steps} loss {ema.get('loss', float('nan')):.4g}", flush=True)
        if step % ckpt_every == 0 or step == end:
            val = _checkpoint(model, opt, sched, source, val_windows, loss_cfg, cfg, info, step, ckpt,
                              (t0, t_data, t_net, n_steps), ema, bar, log, on_checkpoint)
    if bar is not None:
        bar.close()
    if step < cfg.steps:
        return TrainResult(step=step, model_path=out, ckpt_path=ckpt, last_terms=ema, val=val)
    info["steps"] = step
    info["train_seconds"] = round(time.perf_counter() - t0, 1)
    if model.config.uncertainty:
        info.update(uncertainty_reference(model, source.windows(min(cfg.stats_windows, 128), STATS_STREAM)))
    model.eval()
    save_model(out, model.cpu(), extra=info)
    return TrainResult(step=step, model_path=out, ckpt_path=ckpt, last_terms=ema, val=val)


def export_checkpoint(ckpt_path, out) -> Path:
    """Write the model of a (possibly unfinished) training checkpoint as a model file.

    ``extra['steps']`` records the step reached and ``extra['planned_steps']`` the plan, so
    a model exported from an interrupted run says so.
    """
    ck = load_training_checkpoint(ckpt_path)
    model = PVANet(PVANetConfig.from_dict(ck["model_config"]))
    model.load_state_dict(ck["model"])
    model.eval()
    extra = {**ck["extra"], "steps": int(ck["step"]), "planned_steps": int(ck["config"]["steps"])}
    return save_model(out, model, extra=extra)


__all__ = [
    "TrainConfig",
    "export_checkpoint",
    "uncertainty_reference",
    "init_from_parent",
    "TrainResult",
    "train",
    "fit_statistics",
    "validate",
    "TRAIN_KEYS",
    "load_training_checkpoint",
    "save_training_checkpoint",
    "DEFAULT_TRAIN_SUBSETS",
    "DEFAULT_VAL_SUBSETS",
]
