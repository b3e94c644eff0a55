"""Train PVA-Net (keypoint encoder) on windows synthesized from motion capture.

The loop is deliberately plain: batch ``k`` is a pure function of (pool, seed, k)
(:class:`~htd_refine.cues.pva_data.WindowSampler`), so a resumable checkpoint needs only
the model, optimizer, scheduler, step and torch RNG (dropout) states; ``--resume`` then
continues exactly where the interrupted run was.

Two files come out:

* the training checkpoint (``<out>.ckpt.pt`` unless given): ``{"format": CKPT_FORMAT,
  "model": ..., "optimizer": ..., "scheduler": ..., "step", "torch_rng", "config", "extra"}``,
  rewritten atomically every ``ckpt_every`` steps; readable with ``weights_only=True``.
* the model (``out``): :func:`htd_refine.cues.pva.save_model` with target statistics in the
  weights and, in ``extra``, the PCE reference ranges (0.1/99.9 percentiles of the training
  GT per component, m/s and m/s²), the window length, data subsets, steps, seed, command.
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

from ..metrics.pce import pce_range
from .pva import PVALossConfig, PVANet, PVANetConfig, make_optimizer, pva_losses, save_model, train_step
from .pva_data import TRAIN_KEYS, WindowConfig, WindowSampler, collate, pooled_targets, synthesize_window

CKPT_FORMAT = "htd_refine.pva-train/1"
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

    def model_config(self) -> PVANetConfig:
        return PVANetConfig(encoder="keypoint", d_model=self.width, n_blocks=self.blocks, n_heads=self.heads,
                            dropout=self.dropout, kp_hidden=2 * self.width, dyn_dim=self.width,
                            dyn_heads=self.heads, dyn_blocks=2)

    def loss_config(self) -> PVALossConfig:
        return PVALossConfig(alpha_h=self.alpha_h, alpha_v=self.alpha_v, alpha_a=self.alpha_a, alpha_tgm=self.alpha_tgm)


@dataclass
class TrainResult:
    step: int
    model_path: Path
    ckpt_path: Path
    last_terms: dict = field(default_factory=dict)
    val: dict = field(default_factory=dict)


def resolve_subsets(root, requested: Optional[Sequence[str]], default: Sequence[str], exclude: Sequence[str] = ()) -> list[str]:
    """Requested subsets, or the defaults present under ``root``, or (if none) every other subset."""
    from .gt_cache import list_sources

    present = sorted({s for s, _ in list_sources(root)})
    if requested is not None:
        return [s for s in requested if s.lower() != "none"]
    chosen = [s for s in default if s in present]
    return chosen or [s for s in present if s not in exclude]


def fit_statistics(model: PVANet, sampler: WindowSampler, n: int, seed: int) -> dict:
    """Fit the model's TargetStats on ``n`` windows of a separate stream; return PCE ranges."""
    rng = np.random.default_rng([seed, STATS_STREAM])
    idx = rng.choice(len(sampler.pool), size=n, p=sampler.p)
    wins = [synthesize_window(sampler.pool[i], rng, sampler.cfg) for i in idx]
    v, a = pooled_targets(wins)
    model.stats.fit(torch.from_numpy(v), torch.from_numpy(a))
    return {"vel_range": list(pce_range(v)), "acc_range": list(pce_range(a))}


def validation_windows(pool, n: int, seed: int, cfg: WindowConfig) -> list[dict]:
    if not pool:
        return []
    s = WindowSampler(pool, n, seed + VAL_STREAM, dataclasses.replace(cfg, augment=False))
    return s.windows(0, n)


@torch.no_grad()
def validate(model: PVANet, windows: Sequence[dict], loss_cfg: PVALossConfig, chunk: int = 16) -> dict:
    """Mean loss terms over validation windows (eval mode)."""
    if not windows:
        return {}
    model.eval()
    sums: dict[str, float] = {}
    for i in range(0, len(windows), chunk):
        b = collate(windows[i:i + chunk], TRAIN_KEYS)
        t = dict(b)
        t["vel"], t["acc"] = model.normalize_targets(b["vel"], b["acc"])
        out = model(b)
        loss, terms = pva_losses(out, t, loss_cfg)
        n = len(windows[i:i + chunk])
        for k, v in {"loss": loss, **terms}.items():
            sums[k] = sums.get(k, 0.0) + float(v) * n
    return {k: v / len(windows) for k, v in sums.items()}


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
    _atomic_torch_save({
        "format": CKPT_FORMAT, "model_config": model.config.to_dict(), "model": model.state_dict(),
        "optimizer": opt.state_dict(), "scheduler": sched.state_dict(), "step": int(step),
        "torch_rng": torch.get_rng_state(), "config": dataclasses.asdict(cfg), "extra": extra,
    }, path)


def load_training_checkpoint(path) -> dict:
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such checkpoint")
    ck = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(ck, dict) or ck.get("format") != CKPT_FORMAT:
        raise ValueError(f"{path}: not a PVA-Net training checkpoint (format {CKPT_FORMAT!r}); "
                         "a shipped model file cannot be resumed")
    return ck


def train(train_pool, val_pool, cfg: TrainConfig, out: Path, ckpt: Optional[Path] = None, resume: Optional[Path] = None,
          ckpt_every: int = 200, extra: Optional[dict] = None, progress: bool = True, log=None,
          device: str = "cpu", stop_after: Optional[int] = None) -> TrainResult:
    """Train (or resume) and write the model to ``out``; see the module docstring.

    ``stop_after``: end this session after that many steps with a checkpoint (to continue
    later with ``resume``); the model file is written only when all ``cfg.steps`` are done.
    """
    out = Path(out)
    ckpt = Path(ckpt) if ckpt else out.with_name(out.stem + ".ckpt.pt")
    wcfg = WindowConfig(window=cfg.window)
    sampler = WindowSampler(train_pool, cfg.batch, cfg.seed, wcfg)
    loss_cfg = cfg.loss_config()
    val_w = validation_windows(val_pool, cfg.val_windows, cfg.seed, wcfg)

    if resume is not None:
        ck = load_training_checkpoint(resume)
        saved = TrainConfig(**ck["config"])
        if dataclasses.asdict(saved) != dataclasses.asdict(dataclasses.replace(cfg, steps=saved.steps)):
            raise ValueError(f"{resume}: checkpoint was trained with {saved}, not {cfg}; "
                             "resume with the same settings (only --steps may change)")
        if saved.steps != cfg.steps:
            raise ValueError(f"{resume}: checkpoint plans {saved.steps} steps (the LR schedule depends on it), got {cfg.steps}")
        model = PVANet(PVANetConfig.from_dict(ck["model_config"]))
        model.load_state_dict(ck["model"])
        model.to(device)
        opt, sched = make_optimizer(model, cfg.steps, lr=cfg.lr)
        opt.load_state_dict(ck["optimizer"])
        sched.load_state_dict(ck["scheduler"])
        torch.set_rng_state(ck["torch_rng"])
        step = int(ck["step"])
        info = dict(ck["extra"])
    else:
        torch.manual_seed(cfg.seed)
        model = PVANet(cfg.model_config())
        # Start the keypoint head at "output = input detection" (its residual MLP ends at zero):
        # a randomly initialized residual adds pixels of per-frame noise that takes thousands
        # of steps to unlearn (measured: PCK@10 81 vs 95 for the input after 1000 steps).
        torch.nn.init.zeros_(model.kp_head.mlp[-1].weight)
        torch.nn.init.zeros_(model.kp_head.mlp[-1].bias)
        ranges = fit_statistics(model, sampler, cfg.stats_windows, cfg.seed)
        model.to(device)
        opt, sched = make_optimizer(model, cfg.steps, lr=cfg.lr)
        step = 0
        info = {**(extra or {}), **ranges, "window": cfg.window, "window_config": wcfg.to_dict(),
                "train_config": dataclasses.asdict(cfg), "train_windows_clips": len(sampler.pool),
                "train_frames": int(sum(g.num_frames for g in sampler.pool))}

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.steps, initial=step, desc="train-pva", unit="step", dynamic_ncols=True, file=sys.stderr)
    ema: dict[str, float] = {}
    val: dict = {}
    t0 = time.perf_counter()
    end = cfg.steps if stop_after is None else min(cfg.steps, step + stop_after)
    while step < end:
        terms = train_step(model, sampler.batch(step), opt, loss_cfg=loss_cfg, scheduler=sched)
        step += 1
        for k, v in terms.items():
            if math.isfinite(v):
                ema[k] = v if k not in ema else 0.95 * ema[k] + 0.05 * v
        if bar is not None:
            bar.update(1)
            bar.set_postfix({k.replace("L_", ""): f"{v:.3g}" for k, v in ema.items()}, refresh=False)
        if step % ckpt_every == 0 or step == end:
            val = validate(model, val_w, loss_cfg)
            info["val_loss"] = val
            save_training_checkpoint(ckpt, model, opt, sched, step, cfg, info)
            msg = (f"step {step}/{cfg.steps} {time.perf_counter() - t0:.0f}s train "
                   + " ".join(f"{k}={v:.4g}" for k, v in ema.items())
                   + (" | val " + " ".join(f"{k}={v:.4g}" for k, v in val.items()) if val else ""))
            (bar.write if bar is not None else print)(msg)
            if log is not None:
                log(msg)
    if bar is not None:
        bar.close()
    if step < cfg.steps:
        return TrainResult(step=step, model_path=out, ckpt_path=ckpt, last_terms=ema, val=val)
    info["steps"] = step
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


__all__ = ["TrainConfig", "export_checkpoint", "TrainResult", "train", "fit_statistics", "validate", "resolve_subsets",
           "load_training_checkpoint", "save_training_checkpoint", "DEFAULT_TRAIN_SUBSETS", "DEFAULT_VAL_SUBSETS"]
