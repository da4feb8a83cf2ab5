"""``treespec train``: fit the learnable leaves to demonstrations.

Adam with minibatches, a fixed seed, a validation split (by state), early
stopping on the validation loss, checkpoints of the best weights, a rich
progress bar, and the loss curve as CSV (and PNG with matplotlib).
"""

from __future__ import annotations

import copy
import csv
import json
import os
import re
import time
import uuid
from dataclasses import dataclass, field
from dataclasses import fields as fields_of
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from ..errors import TreespecError
from ..files import check_output_folder, write_mark
from ..spec.models import TrainSpec
from ..tree.weights import Weights, load_weights, save_weights, weights_key
from . import rollout_phase
from ._torch import SMALL_GRAPH_OPTIONS, float64_array, fused_adam, torch
from .data import TrainingData, build_training_data
from .demos import load_spec_demos
from .joint_space import build_mlp, mlp_weights
from .modules import LearnedLeafModule
from .objectives import end_to_end_loss, independent_loss, joint_space_loss

MODES = ("end_to_end", "independent", "single_link", "joint_space")


SPEC_NAMES = {"lam": "weights"}  # TrainConfig field -> TrainSpec field, where they differ


PRECISIONS = {"float64": torch.float64, "float32": torch.float32}


def _spec(name: str):
    """The default of the spec's ``train.<name>`` (TrainSpec): the one source of the
    training defaults, for YAML and the command line alike."""
    f = TrainSpec.model_fields[name]
    if f.default_factory is not None:
        return field(default_factory=f.default_factory)  # type: ignore[arg-type]
    return f.default


@dataclass
class TrainConfig:
    mode: str = _spec("mode")
    epochs: int = _spec("epochs")
    batch_size: int = _spec("batch_size")
    lr: float = _spec("lr")
    lr_schedule: str = _spec("lr_schedule")
    lr_final: float = _spec("lr_final")
    clip: float = _spec("clip")
    weight_decay: float = _spec("weight_decay")
    compile: bool = _spec("compile")
    validation: float = _spec("validation")
    patience: int = _spec("patience")
    seed: int = _spec("seed")
    seeds: int = _spec("seeds")
    workers: int | None = None  # processes for the seeds (None: one per core, at most seeds)
    rollout_iterations: int = _spec("rollout_iterations")
    rollout_horizon: float = _spec("rollout_horizon")
    rollout_steps: int | None = _spec("rollout_steps")
    rollout_lr: float = _spec("rollout_lr")
    rollout_warmup: float = _spec("rollout_warmup")
    precision: str = _spec("precision")
    threads: int = _spec("threads")
    device: str = "cpu"
    lam: dict[str, float] = _spec(SPEC_NAMES["lam"])  # lambda_k by task node
    metric_penalty: float = _spec("metric_penalty")
    single_link: str | None = _spec("single_link")
    hidden: list[int] = _spec("hidden")
    progress: bool = True
    checkpoint_every: int = 10
    snapshot_every: int = 0  # keep the weights every N epochs (TrainResult.snapshots); 0: none

    @classmethod
    def from_spec(cls, spec, **overrides) -> TrainConfig:
        """The spec's ``train:`` settings with ``overrides`` (None: keep), validated by the
        same model as the spec, so a command-line value gets the spec's range checks."""
        fields = {k: v for k, v in overrides.items()
                  if v is not None and k in TrainSpec.model_fields}
        try:
            t = TrainSpec.model_validate({**spec.train.model_dump(exclude_unset=True),
                                          **fields})
        except ValidationError as exc:
            raise TreespecError("; ".join(f"--{str(e['loc'][0]).replace('_', '-')}: {e['msg']}"
                                          for e in exc.errors(include_url=False))) from None
        device = overrides.get("device") or "cpu"
        if not re.fullmatch(r"cpu|cuda(:\d+)?", str(device)):
            raise TreespecError(f"--device {device!r}: expected cpu, cuda or cuda:N")
        shared = {f.name: SPEC_NAMES.get(f.name, f.name) for f in fields_of(cls)
                  if SPEC_NAMES.get(f.name, f.name) in TrainSpec.model_fields}
        base = cls(**{k: copy.deepcopy(getattr(t, name)) for k, name in shared.items()})
        for k, v in overrides.items():
            if v is not None and k not in fields:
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
    # the rollout phase's window loss before each of its steps and of its last weights
    rollout_history: list[tuple[int, float]] = field(default_factory=list)
    # the weights at every ``snapshot_every``-th epoch of this run (in memory; a resumed
    # run has those since it resumed), candidates for a selection on rollouts
    snapshots: list[Weights] = field(default_factory=list)
    # how far the policy's rollouts from the demonstrations' starts stray from them (mean
    # squared distance at the same times; rollout_phase.rollout_error); None for trees
    # the rollout phase cannot roll out in torch
    rollout_error: float | None = None
    # with train.seeds > 1: every seed's (seed, rollout_error, best validation, seconds)
    candidates: list[tuple[int, float | None, float, float]] = field(default_factory=list)
    seed: int = 0  # the seed of this run (with train.seeds > 1, of the one kept)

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


def _objective(config, tree, modules, mlp, penalty: bool = True):
    """The mode's loss; ``penalty`` False leaves out the metric penalty (the validation
    loss: the fit alone, comparable across penalty settings)."""
    eps = tree.regularization
    lam = {k: config.lam.get(tree.leaves[k].node, 1.0) for k in modules}
    if config.mode == "joint_space":
        return lambda data: joint_space_loss(mlp, data)
    if config.mode == "end_to_end":
        rho = config.metric_penalty if penalty else 0.0
        vmax = tree.robot.velocity
        return lambda data: end_to_end_loss(modules, data, eps, lam, rho, vmax)
    return lambda data: independent_loss(modules, data, eps, lam)


def _compiled(objective, small: bool):
    """torch.compile of ``objective``; ``small``: its tree's leaves are all learned, on
    affine nodes (the C++ wrapper, _torch.SMALL_GRAPH_OPTIONS)."""
    try:
        return torch.compile(objective, dynamic=False,
                             options=SMALL_GRAPH_OPTIONS if small else None)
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


@dataclass
class _State:
    """Where a run is: what a checkpoint holds besides the weights and Adam's moments."""

    run: str
    key: str  # weights_key of the tree (computed once: it reads the URDF)
    epoch: int = 0
    best: float = float("inf")
    best_epoch: int = 0
    history: list = field(default_factory=list)
    lrs: list = field(default_factory=list)
    schedule: dict | None = None  # the learning-rate schedule's state_dict, when resumed
    group_lrs: list | None = None  # the optimizer's current rates, when resumed
    snapshots: list = field(default_factory=list)  # not in a checkpoint


def _weights_file(tree, config, modules, mlp, state: _State) -> Weights:
    """The weights the modules (or the MLP) hold now, as the run's file."""
    if config.mode == "joint_space":
        return Weights(mlp_weights(mlp), state.key, "joint_space", {}, [],
                       {"joint_names": json.dumps(tree.robot.joint_names),
                        "hidden": json.dumps(config.hidden)}, state.run)
    arrays, leaves = {}, {}
    for k, module in modules.items():
        w = module.weights()
        arrays.update({f"{k}.{a}": v for a, v in w.items()})
        leaves[k] = {"node": tree.leaves[k].node, "dim": tree.leaves[k].dim,
                     "shapes": {a: list(v.shape) for a, v in w.items()}}
    disabled = [k for k, leaf in tree.leaves.items() if leaf.learnable and k not in modules]
    return Weights(arrays, state.key, config.mode, leaves, disabled, {}, state.run)


def _progress(enabled: bool, total: int):
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    return Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                    TextColumn("{task.completed}/{task.total}"),
                    TextColumn("loss {task.fields[loss]:.4g} val {task.fields[val]:.4g}"),
                    TimeElapsedColumn(), disable=not enabled, transient=False)


OUTPUTS = ("weights.safetensors", "checkpoint.safetensors", "loss.csv", "loss.png", "run.json",
           "selection.csv", "rollout.csv", "seeds.csv")
RESUME = "~resume."  # checkpoint tensors that are not weights ('~' is never in a leaf name)


def _checkpoint(out: Path, best: Weights, state: _State, rng, opt, schedule, modules,
                mlp) -> None:
    """Best weights so far (``complete: false``) plus what ``--resume`` needs."""
    current = {f"{RESUME}w.{k}": v for k, v in _current(modules, mlp).items()}
    adam = opt.state_dict()
    for i, st in adam["state"].items():
        for k, v in st.items():
            current[f"{RESUME}adam.{i}.{k}"] = np.atleast_1d(float64_array(v))
    meta = {"epoch": state.epoch, "best": state.best, "best_epoch": state.best_epoch,
            "history": state.history, "lrs": state.lrs, "rng": rng.bit_generator.state,
            "schedule": schedule.state_dict() if schedule is not None else None,
            "lr": [g["lr"] for g in opt.param_groups]}
    ckpt = Weights({**best.arrays, **current}, best.spec_key, best.mode, best.leaves,
                   best.disabled, {**best.extra, "resume": json.dumps(meta)}, state.run,
                   False, state.epoch)
    save_weights(out / "checkpoint.safetensors", ckpt)


def _current(modules, mlp) -> dict[str, np.ndarray]:
    if mlp is not None:
        return mlp_weights(mlp)
    return {f"{k}.{a}": v for k, m in modules.items() for a, v in m.weights().items()}


def _resume(out: Path, key: str, config, rng) -> tuple[_State, dict, dict, Weights]:
    """The state, current weights and Adam state of the checkpoint in ``out``."""
    path = out / "checkpoint.safetensors"
    if not path.is_file():
        raise TreespecError(f"--resume: {path} does not exist; train without --resume")
    ckpt = load_weights(path)
    if ckpt.spec_key != key or ckpt.mode != config.mode:
        raise TreespecError(f"--resume: {path} is a {ckpt.mode} run of another spec; train "
                            "without --resume, or give the spec and mode it was made with")
    try:
        meta = json.loads(ckpt.extra["resume"])
        rng.bit_generator.state = meta["rng"]
        state = _State(ckpt.run, key, int(meta["epoch"]), float(meta["best"]),
                       int(meta["best_epoch"]), [tuple(h) for h in meta["history"]],
                       list(meta["lrs"]), meta.get("schedule"), meta.get("lr"))
    except (KeyError, ValueError, TypeError, RecursionError):
        raise TreespecError(f"--resume: {path} holds no resume state") from None
    current = {k[len(RESUME) + 2:]: v for k, v in ckpt.arrays.items()
               if k.startswith(RESUME + "w.")}
    adam = {k[len(RESUME) + 5:]: v for k, v in ckpt.arrays.items()
            if k.startswith(RESUME + "adam.")}
    best = Weights({k: v for k, v in ckpt.arrays.items() if not k.startswith(RESUME)},
                   ckpt.spec_key, ckpt.mode, ckpt.leaves, ckpt.disabled,
                   {k: v for k, v in ckpt.extra.items() if k != "resume"}, ckpt.run)
    return state, current, adam, best


def _restore_adam(opt, adam: dict[str, np.ndarray]) -> None:
    sd = opt.state_dict()
    state: dict = {}
    for key, value in adam.items():
        i, name = key.split(".", 1)
        t = torch.as_tensor(value.copy())
        # Adam keeps its step count as a scalar tensor of the default dtype (float32)
        state.setdefault(int(i), {})[name] = t.reshape(()).to(torch.get_default_dtype()) \
            if name == "step" else t
    for i, group in state.items():
        ref = opt.param_groups[0]["params"][i]
        for name in ("exp_avg", "exp_avg_sq"):
            if name in group:
                group[name] = group[name].reshape(ref.shape).to(ref.dtype)
    sd["state"] = state
    opt.load_state_dict(sd)


def _clear_outputs(out: Path) -> None:
    """Remove a previous run's files, so none of them is taken for this run's."""
    for name in OUTPUTS:
        (out / name).unlink(missing_ok=True)


def _write_run(out: Path, state: _State, config, status: str,
               rollout_error: float | None = None) -> None:
    info = {"run": state.run, "spec_key": state.key, "mode": config.mode, "status": status,
            "epoch": state.epoch, "time": time.strftime("%Y-%m-%dT%H:%M:%S"),
            "seed": config.seed, "threads": torch.get_num_threads(),
            "precision": config.precision}
    if rollout_error is not None:
        info["rollout_error"] = rollout_error if np.isfinite(rollout_error) else None
    tmp = out / ".run.json.part"
    tmp.write_text(json.dumps(info, indent=2) + "\n")
    os.replace(tmp, out / "run.json")
    write_mark(out, "treespec train")


def train(tree, demos_path: str | Path | None, out: str | Path, config: TrainConfig | None = None,
          data: TrainingData | None = None, resume: bool = False,
          force: bool = False) -> TrainResult:
    """Train ``tree``'s learned leaves on ``config.threads`` torch threads (restored after);
    see :func:`_train`."""
    config = config or TrainConfig.from_spec(tree.source.spec)
    before = torch.get_num_threads()
    torch.set_num_threads(config.threads)
    try:
        return _train(tree, demos_path, out, config, data, resume, force)
    finally:
        torch.set_num_threads(before)


def _train(tree, demos_path: str | Path | None, out: str | Path, config: TrainConfig | None = None,
          data: TrainingData | None = None, resume: bool = False,
          force: bool = False) -> TrainResult:
    """Train ``tree``'s learned leaves (or the joint-space MLP) and write ``out``/weights.

    Every ``checkpoint_every`` epochs ``out/checkpoint.safetensors`` holds the best
    weights so far (marked unfinished) and the state ``resume=True`` continues from.
    Files are written under temporary names and renamed; a new run first removes the
    files of an earlier one in ``out``. Ctrl-C writes a checkpoint, then stops.
    ``out`` is new or empty, or holds an earlier training (``force`` or ``resume``); it
    never holds the demonstrations or the spec, nor lies inside the demonstrations' folder.
    """
    config = config or TrainConfig.from_spec(tree.source.spec)
    check_output_folder(out, "treespec train", [*tree.input_files(), demos_path],
                        force or resume, also=OUTPUTS)
    if config.mode not in MODES:
        raise TreespecError(f"unknown mode '{config.mode}'; known: {', '.join(MODES)}")
    if config.seeds > 1:
        if resume:
            raise TreespecError("--resume continues one training; this spec trains "
                                f"{config.seeds} seeds (train.seeds): set seeds: 1 to resume")
        from .seeds import train_seeds

        return train_seeds(train, _clear_outputs, tree, demos_path, out, config, data)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_mark(out, "treespec train")
    t_start = time.perf_counter()
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    device = _device(config.device)
    names = _learned(tree, config)
    if data is None:
        if demos_path is None:
            raise TreespecError("train: no demonstrations (neither a file nor data)")
        data = build_training_data(tree, load_spec_demos(tree, demos_path))
    # the checks and the rollout error in float64 (the policy's own type); the epochs and
    # the rollout phase in the training's
    exact = data.to(device)
    data = exact.to(device, PRECISIONS[config.precision])
    train_idx, val_idx = _split(len(data), config.validation, rng)  # before a resumed state
    key = weights_key(tree)
    state = _State(f"{time.strftime('%Y%m%dT%H%M%S')}-{uuid.uuid4().hex[:8]}", key)
    best_state: Weights | None = None
    current: dict[str, np.ndarray] = {}
    adam: dict[str, np.ndarray] = {}
    if resume:
        state, current, adam, best_state = _resume(out, key, config, rng)
    else:
        _clear_outputs(out)
    init = {k: {a[len(k) + 1:]: v for a, v in current.items() if a.startswith(k + ".")}
            or tree.leaves[k].weights for k in names}
    dtype = data.q.dtype
    modules = {k: LearnedLeafModule(tree.leaves[k].spec, tree.leaves[k].dim,
                                    init[k]).to(device, dtype) for k in names}
    mlp = build_mlp(tree.robot.dof, config.hidden, config.seed).to(device, dtype) \
        if config.mode == "joint_space" else None
    if mlp is not None and current:
        _load_mlp(mlp, current)
    params = [p for m in (*modules.values(), *([mlp] if mlp else [])) for p in m.parameters()
              if p.requires_grad]
    opt = fused_adam(params, lr=config.lr, weight_decay=config.weight_decay)
    schedule = _schedule(opt, config)
    if adam:
        _restore_adam(opt, adam)
    for group, lr in zip(opt.param_groups, state.group_lrs or [], strict=False):
        group["lr"] = lr
    if schedule is not None and state.schedule:
        schedule.load_state_dict(state.schedule)
    # the rollout phase's node maps (its tree is refused here when it cannot be rolled
    # out), else those of any tree that can be rolled out in torch (None: it cannot)
    rollout = _rollout_setup(config, tree, exact, data, names)
    nodes = rollout[0] if rollout is not None else _torch_nodes(config, tree, exact, names)
    training = _objective(config, tree, modules, mlp)
    step_objective = _compiled(training, nodes is not None) if config.compile else training
    objective = _objective(config, tree, modules, mlp, penalty=False)  # validation
    # without held-out states the best epoch is the one of the lowest training loss (the
    # mean over its batches, already computed; not a second pass over every state)
    val_data = data.subset(torch.as_tensor(val_idx)) if len(val_idx) else None
    with torch.no_grad():
        initial = float(objective(data if val_data is None else val_data))
    if best_state is None:
        best_state = _weights_file(tree, config, modules, mlp, state)
    _write_run(out, state, config, "running")
    try:
        best_state = _epochs(config, data, val_data, train_idx, rng, opt, schedule, objective,
                             step_objective, params, modules, mlp, tree, out, state,
                             best_state)
    except KeyboardInterrupt:
        _checkpoint(out, best_state, state, rng, opt, schedule, modules, mlp)
        _write_run(out, state, config, "interrupted")
        raise
    rollout_history: list[tuple[int, float]] = []
    if rollout is not None:
        best_state, rollout_history = _rollout_phase(config, tree, data, rollout, best_state,
                                                     state, out)
    best_state.complete, best_state.epoch = True, state.best_epoch
    weights_path = save_weights(out / "weights.safetensors", best_state)
    _write_curve(out, state.history, state.lrs, state.run)
    (out / "checkpoint.safetensors").unlink(missing_ok=True)
    error = _rollout_error(tree, exact, nodes, best_state)
    _write_run(out, state, config, "complete", error)
    return TrainResult(config.mode, weights_path, state.history, state.best_epoch,
                       time.perf_counter() - t_start, len(data), initial, state.lrs,
                       rollout_history, state.snapshots, error, seed=config.seed)


def _torch_nodes(config, tree, data, names):
    """The learned leaves' affine node maps (rollout_phase.check_tree) when the whole policy
    can be evaluated in torch at any state; None for the joint-space MLP and trees the
    rollout phase would refuse."""
    if config.mode == "joint_space" or not names:
        return None
    try:
        return rollout_phase.check_tree(tree, data, names)
    except TreespecError:
        return None


def _modules(tree, weights: Weights, names, data: TrainingData) -> dict:
    """Fresh LearnedLeafModules of the leaves ``names`` holding ``weights``, on the device
    and in the dtype of ``data``."""
    return {k: LearnedLeafModule(tree.leaves[k].spec, tree.leaves[k].dim,
                                 weights.leaf(k)).to(data.q.device, data.q.dtype)
            for k in names}


def _rollout_error(tree, data, nodes, weights: Weights) -> float | None:
    """rollout_phase.rollout_error of ``weights`` from the demonstrations' starts (inf where
    a rollout leaves the finite numbers); None without ``nodes`` (:func:`_torch_nodes`) or
    without the demonstrations' times."""
    if nodes is None:
        return None
    try:
        windows = rollout_phase.demonstration_windows(data)
    except TreespecError:
        return None
    velocity = rollout_phase.velocity_function(_modules(tree, weights, nodes, data),
                                               nodes, data.goals, tree.regularization,
                                               tree.robot.velocity)
    with np.errstate(all="ignore"):
        error = rollout_phase.rollout_error(velocity, windows)
    return error if np.isfinite(error) else float("inf")


def _rollout_setup(config, tree, exact: TrainingData, data: TrainingData, names):
    """(the learned leaves' affine node maps, the windows) of the rollout phase, checked
    before the epochs on the float64 data ``exact``, the windows in the training's
    ``data``; None without one."""
    if config.mode != "end_to_end" or config.rollout_iterations == 0:
        return None
    return rollout_phase.check_tree(tree, exact, names), \
        rollout_phase.windows(data, config.rollout_horizon, config.rollout_steps)


def _rollout_phase(config, tree, data, rollout, best_state: Weights, state: _State,
                   out: Path):
    """The rollout phase from the best-validation weights: (the best weights it saw, its
    loss history), the history also in ``out``/rollout.csv."""
    nodes, windows = rollout
    modules = _modules(tree, best_state, nodes, data)
    params = [p for m in modules.values() for p in m.parameters() if p.requires_grad]
    velocity = rollout_phase.velocity_function(modules, nodes, data.goals, tree.regularization,
                                               tree.robot.velocity)
    best, history = rollout_phase.run(
        params, velocity, windows, config.rollout_iterations, config.rollout_lr,
        config.compile, lambda: _weights_file(tree, config, modules, None, state),
        config.rollout_warmup)
    _write_csv(out / "rollout.csv", ["iteration", "window_loss", "run"],
               ((i, v, state.run) for i, v in history))
    return best, history


def _load_mlp(mlp, arrays: dict[str, np.ndarray]) -> None:
    linear = [m for m in mlp if hasattr(m, "weight")]
    with torch.no_grad():
        for i, m in enumerate(linear):
            m.weight.copy_(torch.as_tensor(arrays[f"mlp.W{i}"]))
            m.bias.copy_(torch.as_tensor(arrays[f"mlp.b{i}"]))


def _epochs(config, data, val_data, train_idx, rng, opt, schedule, objective, step_objective,
            params, modules, mlp, tree, out, state: _State, best_state: Weights) -> Weights:
    """Run epochs ``state.epoch + 1 .. config.epochs`` (early stopping); the best weights."""
    with _progress(config.progress, config.epochs) as bar:
        task = bar.add_task(config.mode, total=config.epochs, completed=state.epoch,
                            loss=float("nan"), val=float("nan"))
        for epoch in range(state.epoch + 1, config.epochs + 1):
            if epoch - state.best_epoch > config.patience:
                break
            lr = float(opt.param_groups[0]["lr"])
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
            train_loss = total / len(order)
            if val_data is None:  # no states held out: the epoch's own training loss
                val = train_loss
            else:
                with torch.no_grad():
                    val = float(objective(val_data))
            state.history.append((epoch, train_loss, val))
            state.lrs.append(lr)
            state.epoch = epoch
            bar.update(task, advance=1, loss=train_loss, val=val)
            if val < state.best:
                state.best, state.best_epoch = val, epoch
                best_state = _weights_file(tree, config, modules, mlp, state)
            if config.snapshot_every and epoch % config.snapshot_every == 0:
                snap = _weights_file(tree, config, modules, mlp, state)
                snap.epoch = epoch
                state.snapshots.append(snap)
            if epoch % config.checkpoint_every == 0:
                _checkpoint(out, best_state, state, rng, opt, schedule, modules, mlp)
    return best_state


def _write_csv(path: Path, header: list[str], rows) -> None:
    """``header`` and ``rows`` into ``path``, written under a temporary name and renamed."""
    tmp = path.with_name(f".{path.name}.part")
    with tmp.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    os.replace(tmp, path)


def _write_curve(out: Path, history, lrs, run: str) -> None:
    _write_csv(out / "loss.csv", ["epoch", "train", "validation", "lr", "run"],
               ((*h, lr, run) for h, lr in zip(history, lrs, strict=True)))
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
    fig.savefig(out / ".loss.png.part", dpi=120, format="png",
                metadata={"Description": f"treespec training run {run}"})
    os.replace(out / ".loss.png.part", out / "loss.png")
    plt.close(fig)
