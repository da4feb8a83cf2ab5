"""``treespec train``: fit the learnable leaves to demonstrations.

Adam with minibatches, a fixed seed, a validation split (by state), early
stopping on the validation loss, checkpoints of the best weights, a rich
progress bar, and the loss curve as CSV (and PNG with matplotlib).
"""

from __future__ import annotations

import csv
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from ..errors import TreespecError
from ..weights import Weights, save_weights
from .data import TrainingData, build_training_data
from .demos import load_spec_demos
from .joint_space import build_mlp, mlp_weights
from .modules import LearnedLeafModule
from .objectives import end_to_end_loss, independent_loss, joint_space_loss

MODES = ("end_to_end", "independent", "single_link", "joint_space")


@dataclass
class TrainConfig:
    mode: str = "end_to_end"
    epochs: int = 200
    batch_size: int = 256
    lr: float = 1e-4
    lr_schedule: str = "constant"
    lr_final: float = 0.0
    clip: float = 0.0
    weight_decay: float = 1e-8
    compile: bool = False
    validation: float = 0.1
    patience: int = 50
    seed: int = 0
    device: str = "cpu"
    lam: dict[str, float] = field(default_factory=dict)  # by task node
    single_link: str | None = None
    hidden: list[int] = field(default_factory=lambda: [256, 256])
    progress: bool = True
    checkpoint_every: int = 10

    @classmethod
    def from_spec(cls, spec, **overrides) -> TrainConfig:
        t = spec.train
        base = cls(mode=t.mode, epochs=t.epochs, batch_size=t.batch_size, lr=t.lr,
                   lr_schedule=t.lr_schedule, lr_final=t.lr_final, clip=t.clip,
                   weight_decay=t.weight_decay, compile=t.compile, validation=t.validation,
                   patience=t.patience,
                   seed=t.seed, lam=dict(t.weights), single_link=t.single_link,
                   hidden=list(t.hidden))
        for k, v in overrides.items():
            if v is not None:
                setattr(base, k, v)
        return base


@dataclass
class TrainResult:
    mode: str
    weights: Path
    history: list[tuple[int, float, float]]  # (epoch, train loss, validation loss)
    best_epoch: int
    seconds: float
    states: int
    initial_loss: float  # validation loss of the initial weights
    lrs: list[float] = field(default_factory=list)  # the learning rate of each epoch

    @property
    def first_loss(self) -> float:
        return self.history[0][1]

    @property
    def best_validation(self) -> float:
        return min(h[2] for h in self.history)


def _learned(tree, config: TrainConfig) -> list[str]:
    names = [k for k, leaf in tree.leaves.items() if leaf.learnable]
    if config.mode == "joint_space":
        return []
    if not names:
        raise TreespecError(f"mode '{config.mode}' needs a leaf of type 'learned'; the spec "
                            "has none")
    if config.mode == "single_link":
        chosen = config.single_link or names[0]
        if chosen not in names:
            raise TreespecError(f"single_link: '{chosen}' is not a learned leaf; learned: {names}")
        return [chosen]
    return names


def _device(name: str) -> torch.device:
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise TreespecError("--device cuda: torch finds no CUDA device here; use --device cpu")
    return torch.device(name)


def _split(n: int, fraction: float, rng) -> tuple[np.ndarray, np.ndarray]:
    perm = rng.permutation(n)
    n_val = int(round(fraction * n)) if fraction > 0 else 0
    return perm[n_val:], perm[:n_val]


def _objective(config, tree, modules, mlp):
    eps = tree.regularization
    lam = {k: config.lam.get(tree.leaves[k].node, 1.0) for k in modules}
    if config.mode == "joint_space":
        return lambda data: joint_space_loss(mlp, data)
    if config.mode == "end_to_end":
        return lambda data: end_to_end_loss(modules, data, eps, lam)
    return lambda data: independent_loss(modules, data, eps, lam)


def _compiled(objective):
    try:
        return torch.compile(objective, dynamic=False)
    except Exception as exc:  # torch.compile is unavailable on this platform or Python
        raise TreespecError(f"train.compile: torch.compile is unavailable here ({exc}); "
                            "set compile: false") from None


def _epoch_order(rng, train_idx: np.ndarray, config: TrainConfig) -> np.ndarray:
    """A fresh permutation of the training states; with ``compile`` every batch has the
    same size (the last one is topped up from the epoch's start), so one graph serves all."""
    order = rng.permutation(train_idx)
    short = -len(order) % config.batch_size
    if config.compile and short and len(order) >= config.batch_size:
        order = np.concatenate([order, order[:short]])
    return order


def _schedule(opt, config: TrainConfig):
    if config.lr_schedule == "constant":
        return None
    if config.lr_schedule == "cosine":
        return torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=config.epochs,
                                                          eta_min=config.lr_final)
    raise TreespecError(f"unknown lr_schedule '{config.lr_schedule}'; known: constant, cosine")


def _weights_file(tree, config, modules, mlp) -> Weights:
    if config.mode == "joint_space":
        return Weights(mlp_weights(mlp), tree.source.sha256, "joint_space", {}, [],
                       {"joint_names": json.dumps(tree.robot.joint_names),
                        "hidden": json.dumps(config.hidden)})
    arrays, leaves = {}, {}
    for k, module in modules.items():
        w = module.weights()
        arrays.update({f"{k}.{a}": v for a, v in w.items()})
        leaves[k] = {"node": tree.leaves[k].node, "dim": tree.leaves[k].dim,
                     "shapes": {a: list(v.shape) for a, v in w.items()}}
    disabled = [k for k, leaf in tree.leaves.items() if leaf.learnable and k not in modules]
    return Weights(arrays, tree.source.sha256, config.mode, leaves, disabled)


def _progress(enabled: bool, total: int):
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    return Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                    TextColumn("{task.completed}/{task.total}"),
                    TextColumn("loss {task.fields[loss]:.4g} val {task.fields[val]:.4g}"),
                    TimeElapsedColumn(), disable=not enabled, transient=False)


def train(tree, demos_path: str | Path, out: str | Path, config: TrainConfig | None = None,
          data: TrainingData | None = None) -> TrainResult:
    """Train ``tree``'s learned leaves (or the joint-space MLP) and write ``out``/weights."""
    config = config or TrainConfig.from_spec(tree.source.spec)
    if config.mode not in MODES:
        raise TreespecError(f"unknown mode '{config.mode}'; known: {', '.join(MODES)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    device = _device(config.device)
    names = _learned(tree, config)
    if data is None:
        data = build_training_data(tree, load_spec_demos(tree, demos_path))
    data = data.to(device)
    modules = {k: LearnedLeafModule(tree.leaves[k].spec, tree.leaves[k].dim,
                                    tree.leaves[k].weights).to(device) for k in names}
    mlp = build_mlp(tree.robot.dof, config.hidden, config.seed).to(device) \
        if config.mode == "joint_space" else None
    params = [p for m in (*modules.values(), *([mlp] if mlp else [])) for p in m.parameters()
              if p.requires_grad]
    opt = torch.optim.Adam(params, lr=config.lr, weight_decay=config.weight_decay)
    schedule = _schedule(opt, config)
    objective = _objective(config, tree, modules, mlp)
    step_objective = _compiled(objective) if config.compile else objective
    train_idx, val_idx = _split(len(data), config.validation, rng)
    val_data = data.subset(torch.as_tensor(val_idx if len(val_idx) else train_idx))
    with torch.no_grad():
        initial = float(objective(val_data))
    history, best, best_epoch, lrs = [], np.inf, 0, []
    best_state = _weights_file(tree, config, modules, mlp)
    with _progress(config.progress, config.epochs) as bar:
        task = bar.add_task(config.mode, total=config.epochs, loss=float("nan"), val=float("nan"))
        for epoch in range(1, config.epochs + 1):
            lrs.append(float(opt.param_groups[0]["lr"]))
            order = _epoch_order(rng, train_idx, config)
            total = 0.0
            for start in range(0, len(order), config.batch_size):
                batch = data.subset(torch.as_tensor(order[start:start + config.batch_size]))
                loss = step_objective(batch)
                if not torch.isfinite(loss):
                    raise TreespecError(f"training diverged at epoch {epoch} (loss {float(loss)})"
                                        f"; try a smaller --lr than {config.lr}")
                opt.zero_grad()
                loss.backward()
                if config.clip > 0:
                    torch.nn.utils.clip_grad_norm_(params, config.clip)
                opt.step()
                total += float(loss.detach()) * len(batch)
            if schedule is not None:
                schedule.step()
            with torch.no_grad():
                val = float(objective(val_data))
            history.append((epoch, total / len(order), val))
            bar.update(task, advance=1, loss=history[-1][1], val=val)
            if val < best:
                best, best_epoch = val, epoch
                best_state = _weights_file(tree, config, modules, mlp)
                if epoch % config.checkpoint_every == 0:
                    save_weights(out / "checkpoint.safetensors", best_state)
            if epoch - best_epoch >= config.patience:
                break
    weights_path = save_weights(out / "weights.safetensors", best_state)
    _write_curve(out, history, lrs)
    return TrainResult(config.mode, weights_path, history, best_epoch,
                       time.perf_counter() - t_start, len(data), initial, lrs)


def _write_curve(out: Path, history, lrs) -> None:
    with (out / "loss.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["epoch", "train", "validation", "lr"])
        w.writerows((*h, lr) for h, lr in zip(history, lrs, strict=True))
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    e, tr, va = zip(*history, strict=True)
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.semilogy(e, tr, label="train")
    ax.semilogy(e, va, label="validation")
    ax.set_xlabel("epoch")
    ax.set_ylabel("loss")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "loss.png", dpi=120)
    plt.close(fig)
