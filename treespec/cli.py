"""The ``treespec`` command: thin commands over the Python API.

Every spec error prints ``FILE:LINE:COL: dotted.path: message`` lines on
stderr and exits with status 2, without a traceback.
"""

from __future__ import annotations

import math
import sys
import warnings
from functools import wraps
from pathlib import Path

import click

from .errors import TreespecError, TreespecWarning

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
MAX_STEPS = 1_000_000  # rollout steps (duration / dt): the trajectory is held in memory


def reports_errors(fn):
    """Turn a TreespecError into located lines on stderr and exit status 2."""

    @wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except TreespecError as exc:
            for issue in exc.issues:
                click.echo(f"{issue}", err=True)
            sys.exit(EXIT_USAGE)
        except KeyboardInterrupt:  # outputs are written whole or not at all
            click.echo("treespec: interrupted; nothing half-written was left", err=True)
            sys.exit(EXIT_INTERRUPTED)
        except OSError as exc:  # unwritable output directory, full disk, ...
            where = f"{exc.filename}: " if exc.filename else ""
            click.echo(f"{where}{exc.strerror or exc}; choose a folder you can write to "
                       "(or free space)", err=True)
            sys.exit(EXIT_USAGE)

    return wrapper


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    if issubclass(category, TreespecWarning):
        click.echo(f"treespec: warning: {message}", err=True)
    else:
        _default_showwarning(message, category, filename, lineno, file, line)


_default_showwarning = warnings.showwarning


class Number(click.ParamType):
    """A finite float (NaN and infinity refused) with optional lower and upper bounds."""

    name = "number"

    def __init__(self, low: float | None = None, open_low: bool = True, integer: bool = False,
                 high: float | None = None):
        self.low, self.open_low, self.integer, self.high = low, open_low, integer, high

    def convert(self, value, param, ctx):
        if isinstance(value, int | float) and not isinstance(value, bool):
            number = value
        else:
            try:
                number = int(value) if self.integer else float(value)
            except ValueError:
                self.fail(f"{value!r} is not {'an integer' if self.integer else 'a number'}",
                          param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        if self.low is not None and (number < self.low or (self.open_low and number == self.low)):
            self.fail(f"{value!r} must be {'above' if self.open_low else 'at least'} "
                      f"{self.low:g}", param, ctx)
        if self.high is not None and number > self.high:
            self.fail(f"{value!r} must be at most {self.high:g}", param, ctx)
        return number


POSITIVE = Number(0.0)


def _steps(duration: float, dt: float) -> None:
    if dt > duration:
        raise click.BadParameter(f"the step {dt} s is longer than the duration {duration} s",
                                 param_hint="'--dt'")
    if duration / dt > MAX_STEPS:
        raise click.BadParameter(f"{duration} s in steps of {dt} s is more than {MAX_STEPS} "
                                 "steps", param_hint="'--dt'")


spec_arg = click.argument("spec", type=click.Path(dir_okay=False, path_type=Path))
force_opt = click.option("--force", is_flag=True,
                         help="replace what an earlier treespec command wrote into OUT")
no_learned_opt = click.option("--no-learned", is_flag=True,
                              help="the spec's hand-designed part only (its learned leaves "
                              "left out)")
no_check_opt = click.option("--no-check-spec", "no_check", is_flag=True,
                            help="use weights trained for other learned leaves or another "
                            "tree above them")
tolerance_opt = click.option("--tolerance", type=POSITIVE, default=0.02, show_default=True,
                             help="goal distance for success (m)")


def _files(values) -> list[Path]:
    """The arguments of a repeatable option that name files (the others are values)."""
    return [Path(v) for v in values if v and not v[0].isdigit() and v[0] not in "-+.,"
            and "," not in v]


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="treespec")
def cli() -> None:
    """Compile YAML transform trees into stable velocity policies."""


@cli.command()
@spec_arg
@reports_errors
def validate(spec: Path) -> None:
    """Check SPEC and print a one-screen summary."""
    from .spec import load_spec  # the tree layer only: no back end to import
    from .tree.build import build_tree

    tree = build_tree(load_spec(spec))
    click.echo(tree.summary())
    click.echo(f"{spec}: valid")


@cli.command()
@spec_arg
@reports_errors
def info(spec: Path) -> None:
    """Summary of SPEC with the compiled graph's sizes."""
    from rich.console import Console
    from rich.table import Table

    from .backend.blocks import compile_functions
    from .spec import load_spec
    from .tree.build import build_tree

    tree = build_tree(load_spec(spec))
    click.echo(tree.summary())
    table = Table("function", "instructions", "inputs", "outputs", title="compiled functions")
    for f in compile_functions(tree).values():
        shapes = [f"{f.size1_out(i)}x{f.size2_out(i)}" for i in range(f.n_out())]
        table.add_row(f.name(), str(f.n_instructions()),
                      ", ".join(f"{f.name_in(i)}[{f.numel_in(i)}]" for i in range(f.n_in())),
                      ", ".join(shapes))
    Console(width=120).print(table)


@cli.command("compile")
@spec_arg
@click.option("-o", "--output", "out", type=click.Path(file_okay=False, path_type=Path),
              required=True, help="directory to write the saved policy to")
@click.option("--target", type=click.Choice(["casadi", "c"]), default="casadi", show_default=True,
              help="casadi: serialized CasADi functions; c: C99 source, header and build files")
@click.option("--weights", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="trained weights (treespec train) to bake into the policy")
@no_check_opt
@force_opt
@no_learned_opt
@reports_errors
def compile_cmd(spec: Path, out: Path, target: str, weights: Path | None, no_check: bool,
                force: bool, no_learned: bool) -> None:
    """Compile SPEC and write the policy to OUT (with manifest.json)."""
    from .files import check_output_folder

    tree = _tree(spec, no_learned, weights)
    check_output_folder(out, "treespec compile", [*tree.input_files(), weights], force)
    policy = tree.compile(weights=weights, native=False, check_spec=not no_check)
    if target == "casadi":
        from .policy.saved import save_policy

        save_policy(policy, out, force, [weights])
        click.echo(f"wrote {out}/ ({len(policy.functions)} CasADi functions, manifest.json)")
        return
    from .backend.codegen import export_c

    result = export_c(policy, out, force=force, inputs=[weights])
    click.echo(f"wrote {out}/: " + ", ".join(p.name for p in result.files))
    for message in result.messages:
        click.echo(message)


@cli.command()
@spec_arg
@click.option("--demos", type=click.Path(path_type=Path), default=None,
              help="an .npz file or a folder of CSV files (default: the spec's train.demos)")
@click.option("--mode", type=click.Choice(["end_to_end", "independent", "single_link",
                                           "joint_space"]), default=None)
@click.option("-o", "--output", "out", type=click.Path(file_okay=False, path_type=Path),
              required=True)
@click.option("--epochs", type=Number(1, open_low=False, integer=True), default=None)
@click.option("--batch-size", type=Number(1, open_low=False, integer=True), default=None)
@click.option("--lr", type=POSITIVE, default=None)
@click.option("--lr-schedule", type=click.Choice(["constant", "cosine"]), default=None)
@click.option("--weight-decay", type=Number(0.0, open_low=False), default=None)
@click.option("--metric-penalty", type=Number(0.0, open_low=False), default=None,
              help="end_to_end: weight of the learned leaves' share of the root metric")
@click.option("--seed", type=Number(0, open_low=False, integer=True), default=None)
@click.option("--seeds", type=Number(1, open_low=False, integer=True), default=None,
              help="train this many seeds and keep the one whose rollouts do best "
              "(default the spec's train.seeds)")
@click.option("--workers", type=Number(1, open_low=False, integer=True), default=None,
              help="processes for the seeds (default: one per core)")
@click.option("--rollout-iterations", type=Number(0, open_low=False, integer=True), default=None,
              help="end_to_end: Adam steps of the rollout-matching phase after the epochs "
              "(0: none; default the spec's train.rollout_iterations)")
@click.option("--single-link", default=None, help="the learned leaf of single_link mode")
@click.option("--precision", type=click.Choice(["float64", "float32"]), default=None,
              help="the type the training computes in; the weights are float64 either way "
              "(default the spec's train.precision)")
@click.option("--threads", type=Number(1, open_low=False, integer=True, high=256), default=None,
              help="torch threads of the training (default the spec's train.threads, 1; "
              "recorded in run.json)")
@click.option("--compile/--no-compile", "compile_", default=None,
              help="torch.compile the loss (default: the spec's train.compile)")
@click.option("--device", default="cpu", show_default=True, help="cpu, or cuda[:N] when available")
@click.option("--resume", is_flag=True, help="continue the run whose checkpoint is in OUT")
@click.option("--select-starts", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              default=None, help="held-out starts (.npy or CSV, N x dof): choose among the "
              "best-validation weights and a snapshot every 10 epochs by rolling them out")
@click.option("--select-duration", type=POSITIVE, default=12.0, show_default=True,
              help="s, the selection rollouts' horizon")
@click.option("--select-tolerance", type=POSITIVE, default=0.03, show_default=True,
              help="a goal reached: within this distance (m, or about rad for axes)")
@click.option("--force", is_flag=True, help="replace an earlier training's files in OUT")
@reports_errors
def train(spec: Path, demos: Path | None, mode: str | None, out: Path, epochs, batch_size, lr,
          lr_schedule, weight_decay, metric_penalty, seed, seeds, workers, rollout_iterations,
          single_link, precision, threads, compile_, device,
          resume, select_starts, select_duration, select_tolerance, force) -> None:
    """Train SPEC's learned leaves on demonstrations; write OUT/weights.safetensors."""
    from .policy.compiled import load

    tree = load(spec)
    from .learn.train import TrainConfig
    from .learn.train import train as run_train

    config = TrainConfig.from_spec(tree.source.spec, mode=mode, epochs=epochs,
                                   batch_size=batch_size, lr=lr, lr_schedule=lr_schedule,
                                   weight_decay=weight_decay, metric_penalty=metric_penalty,
                                   seed=seed, seeds=seeds, workers=workers,
                                   rollout_iterations=rollout_iterations,
                                   single_link=single_link, precision=precision,
                                   threads=threads, compile=compile_, device=device)
    starts = None
    if select_starts is not None:
        from .apps.evaluate import parse_starts

        starts = parse_starts([str(select_starts)], tree.robot.dof)
        config.snapshot_every = config.checkpoint_every
    path = _demos_path(tree, demos)
    from .files import check_output_folder
    from .learn.train import OUTPUTS

    # before the demonstrations are read (train checks again, without the starts file)
    check_output_folder(out, "treespec train", [*tree.input_files(), path, select_starts],
                        force or resume, also=OUTPUTS)
    from .learn.data import build_training_data

    loaded = _load_demos(tree, path)  # read once: for the report and for training
    _report_barriers(tree, loaded)
    try:
        result = run_train(tree, path, out, config, build_training_data(tree, loaded),
                           resume=resume, force=force)
    except KeyboardInterrupt:
        click.echo(f"interrupted: {out / 'checkpoint.safetensors'} holds the best weights so "
                   "far, marked as an unfinished run; continue with --resume", err=True)
        sys.exit(EXIT_INTERRUPTED)
    click.echo(f"{result.mode}: {len(result.history)} epochs on {result.states} states in "
               f"{result.seconds:.1f} s; loss {result.first_loss:.4g} -> best validation "
               f"{result.best_validation:.4g} (epoch {result.best_epoch})")
    if result.rollout_history:
        losses = [v for _, v in result.rollout_history]
        click.echo(f"rollout phase: {len(losses) - 1} steps; window loss {losses[0]:.4g} -> "
                   f"best {min(losses):.4g}")
    for seed_, error, validation, seconds in result.candidates:
        chosen = " (kept)" if seed_ == result.seed else ""
        click.echo(f"seed {seed_}: rollout error "
                   f"{'-' if error is None else format(error, '.4g')}, best validation "
                   f"{validation:.4g}, {seconds:.1f} s{chosen}")
    click.echo(f"wrote {result.weights}, {out / 'loss.csv'}")
    if starts is not None:
        _select(tree, result, starts, select_duration, select_tolerance, out)


def _select(tree, result, starts, duration: float, tolerance: float, out: Path) -> None:
    """Replace the best-validation weights by the candidate that does best on rollouts
    from ``starts`` (treespec.apps.select); write OUT/selection.csv."""
    import csv

    from .apps.scene import CollisionChecker
    from .apps.select import run_candidates, select_by_rollout
    from .tree.weights import save_weights

    candidates = run_candidates(result)
    checker = CollisionChecker.from_tree(tree) if tree.scene else None
    chosen, scored = select_by_rollout(tree, candidates, starts, duration, 0.02, tolerance,
                                       checker, result.history)
    with open(out / "selection.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["epoch", "validation", "success", "reached", "time_to_goal", "chosen"])
        for c in scored:
            w.writerow([c.epoch, f"{c.validation:.6g}", c.success, c.reached,
                        c.time_to_goal, int(c.epoch == chosen.epoch)])
    first, pick = scored[0], next(c for c in scored if c.epoch == chosen.epoch)
    if chosen is not candidates[0]:  # not the best-validation weights
        save_weights(result.weights, chosen)
    click.echo(f"selected epoch {pick.epoch} on rollouts from {len(starts)} starts: success "
               f"{pick.success:.2f}, reached {pick.reached:.2f}, median time to the goals "
               f"{pick.time_to_goal:.2f} s (best validation, epoch {first.epoch}: success "
               f"{first.success:.2f}, reached {first.reached:.2f}); wrote "
               f"{out / 'selection.csv'}")


def _report_barriers(tree, demos) -> None:
    """Say which demonstration states lie inside or near a hand-designed barrier."""
    from .learn.checks import barrier_hits

    hits = barrier_hits(tree, demos)
    if not hits:
        return
    click.echo(f"{len(hits)} hand-designed barriers are active on the demonstrations (their "
               "push can dwarf the learned leaves'; move the demonstrations, or lower the "
               "barrier's cutoff or gain):", err=True)
    for hit in hits[:10]:
        click.echo(f"  {hit.describe()}", err=True)
    if len(hits) > 10:
        click.echo(f"  ... and {len(hits) - 10} more", err=True)


@cli.command()
@spec_arg
@click.option("--demos", type=click.Path(path_type=Path), default=None,
              help="an .npz file or a folder of CSV files (default: the spec's train.demos)")
@click.option("--margin", type=Number(0.0, high=1.0), default=0.8, show_default=True,
              help="the suggested cutoff as a fraction of the clearance")
@reports_errors
def clearance(spec: Path, demos: Path | None, margin: float) -> None:
    """How close SPEC's demonstrations come to each object of its collision leaves, and
    the cutoffs that keep the barriers off them (to paste into the leaves' cutoffs)."""
    from .learn.checks import clearances
    from .policy.compiled import load

    tree = load(spec)
    if not tree.groups:
        raise TreespecError(f"{spec}: the spec has no collision leaf")
    path = _demos_path(tree, demos)
    rows = clearances(tree, _load_demos(tree, path), margin)
    for row in rows:
        click.echo(row.describe())
    for leaf in tree.groups:
        lower = {r.obj: r.suggested for r in rows if r.leaf == leaf and r.suggested is not None
                 and r.suggested < r.cutoff}
        if lower:
            text = ", ".join(f"{o}: {c:g}" for o, c in lower.items())
            click.echo(f"{leaf}: cutoffs: {{{text}}}")


def _tree(spec: Path, no_learned: bool = False, weights: Path | None = None):
    """SPEC's tree, or with ``no_learned`` its hand-designed part (tree.build.hand_designed)."""
    from .policy.compiled import load

    tree = load(spec)
    if no_learned:
        if weights is not None:
            raise TreespecError("--weights sets learned leaves' weights; --no-learned leaves "
                                "them out: give one of the two")
        from .tree.build import hand_designed

        tree = hand_designed(tree)
    return tree


def _demos_path(tree, demos: Path | None) -> Path:
    """``--demos``, else the spec's ``train.demos`` (relative to the spec)."""
    if demos is not None:
        return demos
    if not tree.source.spec.train.demos:
        raise TreespecError("no demonstrations: give --demos or set train.demos in the spec")
    return tree.source.base_dir / tree.source.spec.train.demos


def _load_demos(tree, path: Path | None):
    if path is None:
        return []
    from .learn.demos import load_spec_demos

    return load_spec_demos(tree, path)


@cli.command("rollout")
@spec_arg
@click.option("--weights", type=click.Path(dir_okay=False, path_type=Path), default=None)
@click.option("--q0", "q0", multiple=True, required=True,
              help="a start 'q1,q2,...' (repeatable), or a .npy/.csv file of starts")
@click.option("--duration", type=POSITIVE, default=5.0, show_default=True, help="seconds")
@click.option("--dt", type=POSITIVE, default=0.01, show_default=True,
              help="integration step (s)")
@click.option("--method", type=click.Choice(["rk4", "euler"]), default="rk4", show_default=True)
@click.option("--param", "params", multiple=True, help="NAME=V1,V2,... (repeatable)")
@click.option("--demos", type=click.Path(path_type=Path), default=None,
              help="demonstrations to draw beside the rollouts")
@click.option("--frame", default=None, help="end-effector frame (default: the attractor's)")
@click.option("-o", "--output", "out", type=click.Path(file_okay=False, path_type=Path),
              required=True)
@no_check_opt
@click.option("--explain", is_flag=True, help="also write explain.csv and explain.png: along "
              "the first rollout, each leaf's share of the root metric and each goal's distance")
@force_opt
@no_learned_opt
@reports_errors
def rollout_cmd(spec, weights, q0, duration, dt, method, params, demos, frame, out,
                no_check, explain, force, no_learned) -> None:
    """Integrate qd = pi(q) from one or many starts; write trajectories and plots."""
    from .apps.evaluate import parse_params, parse_starts, run_rollout

    _steps(duration, dt)
    from .files import check_output_folder

    tree = _tree(spec, no_learned, weights)
    inputs = [weights, demos, *_files(q0)]
    check_output_folder(out, "treespec rollout", [*tree.input_files(), *inputs], force)
    policy = tree.compile(weights=weights, check_spec=not no_check)
    starts = parse_starts(list(q0), tree.robot.dof)
    from .apps.evaluate import warn_outside_limits

    warn_outside_limits(tree, starts)
    values = parse_params(list(params), tree.params)
    summary = run_rollout(tree, policy, starts, duration, dt, method, values, out,
                          _load_demos(tree, demos), frame, explain, force, inputs)
    click.echo(f"{summary['starts']} rollouts x {summary['steps']} {method} steps of {dt} s; "
               f"wrote " + ", ".join(summary["files"]))
    from .apps.summary import rollout_summary

    for line in rollout_summary(tree, policy, summary["traj"], values):
        click.echo(line)


@cli.command("sim")
@spec_arg
@click.option("--weights", type=click.Path(dir_okay=False, path_type=Path), default=None)
@click.option("--starts", "starts", multiple=True, required=True,
              help="a start 'q1,q2,...' (repeatable), or a .npy/.csv file of starts")
@click.option("--duration", type=POSITIVE, default=8.0, show_default=True, help="seconds")
@click.option("--rate", type=POSITIVE, default=1000.0, show_default=True,
              help="control ticks per second")
@click.option("--latency", type=Number(0, open_low=False, integer=True), default=0,
              show_default=True, help="ticks between a command and its effect")
@click.option("--backend", type=click.Choice(["c", "python"]), default=None,
              help="the step function: the exported C (default where a compiler is) or the "
                   "Python policy")
@click.option("--no-rate-limit", "no_limit", is_flag=True,
              help="the policy's command as it is (Python backend)")
@click.option("--param", "params", multiple=True, help="NAME=V1,V2,... (repeatable)")
@tolerance_opt
@click.option("--no-frames", "no_frames", is_flag=True,
              help="skip frames.png and motion.gif (the first start, rendered offscreen)")
@click.option("-o", "--output", "out", type=click.Path(file_okay=False, path_type=Path),
              required=True)
@no_check_opt
@force_opt
@no_learned_opt
@reports_errors
def sim_cmd(spec, weights, starts, duration, rate, latency, backend, no_limit, params,
            tolerance, no_frames, out, no_check, force, no_learned) -> None:
    """Run the policy's rate-limited step in a control loop on a MuJoCo model of the robot."""
    from .apps.evaluate import parse_params, parse_starts
    from .apps.sim import require_mujoco, run_sim
    from .files import check_output_folder

    require_mujoco()
    tree = _tree(spec, no_learned, weights)
    inputs = [weights, *_files(starts)]
    check_output_folder(out, "treespec sim", [*tree.input_files(), *inputs], force)
    policy = tree.compile(weights=weights, check_spec=not no_check)
    Q0 = parse_starts(list(starts), tree.robot.dof)
    values = parse_params(list(params), tree.params)
    if backend is None:
        from .backend.native import compiler_command

        backend = "c" if compiler_command() is not None and not no_limit else "python"
    report = run_sim(tree, policy, Q0, duration, rate, latency, backend, not no_limit, values,
                     out, tolerance, force, inputs, frames=not no_frames)
    v = report["violations_per_1000_ticks"]
    click.echo(f"{len(report['runs'])} runs x {duration} s at {rate:g} Hz ({backend} step"
               f"{', rate-limited' if not no_limit else ''}, latency {latency}); success "
               f"{report['success_rate']:.0%}")
    click.echo(f"  command-limit violations per 1,000 ticks: velocity {v['velocity']:.3g}, "
               f"acceleration {v['acceleration']:.3g}, jerk {v['jerk']:.3g}")
    for r in report["runs"]:
        contact = max((c["depth"] for c in r["contacts"] if c["with"] == "scene"), default=0.0)
        line = (f"  start {r['start']}: {'success' if r['success'] else 'FAILED'}; goal "
                + ", ".join(f"{k} {e:.4f} m" for k, e in r["final_errors"].items())
                + f"; deepest scene contact {contact * 1e3:.1f} mm; tracking error "
                f"{r['tracking_error']:.3g} rad/s; peak torque "
                f"{r['peak_torque_fraction']:.0%} of the limit; {r['real_time_factor']:.1f}x "
                "real time")
        if not r["stable"]:
            line += f"; UNSTABLE at tick {r['unstable_at_tick']} (the log stops there)"
        click.echo(line)
    if report["frames_error"]:
        click.echo(f"warning: no frames: {report['frames_error']}", err=True)
    click.echo(f"wrote {out / 'log.npz'}, {out / 'metrics.json'}" +
               "".join(f", {out / f}" for f in report["frames"] or []))


@cli.command("evaluate")
@spec_arg
@click.option("--weights", type=click.Path(dir_okay=False, path_type=Path), default=None)
@click.option("--demos", type=click.Path(path_type=Path), required=True)
@click.option("--starts", "starts", multiple=True,
              help="novel starts for the success rate: 'q1,...' or a .npy/.csv file")
@click.option("--duration", type=POSITIVE, default=10.0, show_default=True, help="seconds")
@click.option("--dt", type=POSITIVE, default=0.01, show_default=True, help="step (s)")
@tolerance_opt
@click.option("-o", "--output", "out", type=click.Path(file_okay=False, path_type=Path),
              required=True)
@no_check_opt
@force_opt
@no_learned_opt
@reports_errors
def evaluate_cmd(spec, weights, demos, starts, duration, dt, tolerance, out, no_check,
                 force, no_learned) -> None:
    """Position and orientation error against DEMOS; success rate from novel starts."""
    from .apps.evaluate import parse_starts, run_evaluate

    _steps(duration, dt)
    from .files import check_output_folder

    tree = _tree(spec, no_learned, weights)
    inputs = [weights, demos, *_files(starts)]
    check_output_folder(out, "treespec evaluate", [*tree.input_files(), *inputs], force)
    policy = tree.compile(weights=weights, check_spec=not no_check)
    default = None
    if any(leaf.learnable for leaf in tree.leaves.values()) and any(
            not leaf.learnable for leaf in tree.leaves.values()):
        from .tree.build import hand_designed

        bare = hand_designed(tree)
        default = (bare, bare.compile())
    Q0 = parse_starts(list(starts), tree.robot.dof) if starts else None
    if Q0 is not None:
        from .apps.evaluate import warn_outside_limits

        warn_outside_limits(tree, Q0, "--starts")
    report = run_evaluate(tree, policy, _load_demos(tree, demos), Q0, duration, dt, tolerance,
                          out, force, inputs, default)
    for label, r in (("", report), ("hand-designed default: ", report.get("hand_designed"))):
        if r is None:
            continue
        click.echo(f"{label}position error {r['position_error']:.4f} m, orientation error "
                   f"{r['orientation_error']:.4f} rad over {len(r['demos'])} demos")
        if r["success_rate"] is not None:
            click.echo(f"{label}success {r['success_rate']:.0%} of {len(r['outcomes'])} "
                       "starts")
    click.echo(f"wrote {out / 'metrics.json'}")


@cli.command()
@click.argument("robot")
@click.option("-o", "--output", "out", type=click.Path(dir_okay=False, path_type=Path),
              default=None, help="write the bodies: section here (default: print it)")
@click.option("--overshoot", type=POSITIVE, default=0.02, show_default=True,
              help="how far a sphere may reach outside the geometry (m)")
@click.option("--coverage", type=Number(0.0, high=1.0), default=0.99, show_default=True,
              help="fraction of the surface the spheres must contain")
@click.option("--link", "links", multiple=True, help="only these links (repeatable)")
@click.option("--seed", type=Number(0, open_low=False, integer=True), default=0)
@reports_errors
def spheres(robot: str, out: Path | None, overshoot: float, coverage: float, links, seed) -> None:
    """Fit spheres to ROBOT's collision geometry (a spec, a URDF or a robot name)."""
    import time

    from .tree.geometry.spheres import bodies_yaml, fit_robot

    model = _robot_of(robot)
    if out is not None:
        from .files import check_output_file

        check_output_file(out, _robot_files(robot, model))
    t0 = time.perf_counter()
    fits = fit_robot(model, overshoot, coverage, list(links) or None, seed)
    seconds = time.perf_counter() - t0
    for f in fits:
        click.echo(f"{f.link:24s} {len(f.spheres):3d} spheres  coverage {f.coverage:.4f}  "
                   f"overshoot {f.overshoot * 100:.2f} cm  ({f.triangles} triangles)",
                   err=out is None)
    for f in fits:
        if f.overshoot > overshoot or f.coverage < coverage:
            click.echo(f"treespec: warning: {f.link}: coverage {f.coverage:.4f}, overshoot "
                       f"{f.overshoot * 100:.2f} cm, outside the requested {coverage} and "
                       f"{overshoot * 100:g} cm (a mesh that is not closed, or thin parts); "
                       "check its spheres with treespec view", err=True)
    click.echo(f"{sum(len(f.spheres) for f in fits)} spheres on {len(fits)} links in "
               f"{seconds:.1f} s", err=out is None)
    header = (f"treespec spheres {robot}: overshoot <= {overshoot} m, coverage >= {coverage} "
              f"(of 10,000 surface samples per link)")
    text = bodies_yaml(fits, header)
    if out is None:
        click.echo(text, nl=False)
    else:
        from .files import write_file

        write_file(out, text, _robot_files(robot, model))
        click.echo(f"wrote {out}")


def _robot_files(value: str, robot) -> list[Path]:
    """The files ``treespec spheres`` reads: the spec, the URDF and its meshes."""
    files = [Path(value)] if value.endswith((".yaml", ".yml")) else []
    if robot.urdf_path is not None:
        files.append(Path(robot.urdf_path))
        files += [Path(g.meshPath) for g in robot.collision_model("spheres").geometryObjects
                  if g.meshPath]
    return files


@cli.command()
@click.argument("robot")
@reports_errors
def robot(robot: str) -> None:
    """What ROBOT (a spec, a URDF or an example-robot-data name) offers a spec: joints in
    q order with limits, links with their collision geometry, and frames."""
    from .apps.robot_info import describe_robot

    for line in describe_robot(_robot_of(robot)):
        click.echo(line)


def _robot_of(value: str):
    """The robot of a spec file, or of a URDF path or example-robot-data name."""
    from .spec.models import UrdfRobotSpec
    from .spec.source import SourceMap
    from .tree.robot import build_urdf_robot

    if value.endswith((".yaml", ".yml")):
        from .policy.compiled import load

        return load(Path(value)).robot
    smap = SourceMap(value)
    smap.positions[()] = (1, 1)
    return build_urdf_robot(UrdfRobotSpec(urdf=value), Path.cwd(), smap)


@cli.command()
def schema() -> None:
    """Print the JSON schema of the spec format."""
    stored = Path(__file__).parent / "spec" / "treespec.schema.json"  # `make schema` writes it
    if stored.is_file():  # (a test keeps it equal to the models' schema)
        click.echo(stored.read_text(encoding="utf-8"), nl=False)
        return
    from .spec import schema_json

    click.echo(schema_json(), nl=False)


@cli.command()
@spec_arg
@click.option("--q", "q", required=True, help="the configuration 'q1,q2,...' (rad or m)")
@click.option("--param", "params", multiple=True, help="NAME=V1,V2,... (repeatable)")
@click.option("-o", "--output", "out", type=click.Path(dir_okay=False, path_type=Path),
              default=Path("scene.png"), show_default=True)
@reports_errors
def view(spec: Path, q: str, params, out: Path) -> None:
    """Draw the robot of SPEC at a configuration, its body spheres and the scene (PNG)."""
    from .apps.evaluate import parse_params, parse_starts
    from .apps.figures import check_figure_name
    from .apps.view import draw_scene
    from .files import check_output_file
    from .policy.compiled import load

    check_figure_name(out)
    tree = load(spec)
    check_output_file(out, tree.input_files())
    if tree.robot.model is None:
        raise TreespecError("treespec view draws URDF robots; this spec is a point system")
    start = parse_starts([q], tree.robot.dof)[0]
    draw_scene(tree, start, out, parse_params(list(params), tree.params))
    click.echo(f"wrote {out}")


@cli.command()
@spec_arg
@click.option("-o", "--output", "out", type=click.Path(dir_okay=False, path_type=Path),
              default=Path("tree.png"), show_default=True)
@reports_errors
def graph(spec: Path, out: Path) -> None:
    """Draw SPEC's transform tree (root, task nodes, leaves) to a PNG."""
    from .apps.figures import check_figure_name
    from .apps.plots import draw_tree
    from .files import check_output_file
    from .policy.compiled import load

    check_figure_name(out)
    tree = load(spec)
    check_output_file(out, tree.input_files())
    draw_tree(tree, out)
    click.echo(f"wrote {out}")


@cli.command()
@spec_arg
@click.option("-o", "--output", "out", type=click.Path(file_okay=False, path_type=Path),
              default=Path("out/demo"), show_default=True)
@click.option("--duration", type=POSITIVE, default=6.0, show_default=True,
              help="rollout length (s)")
@click.option("--dt", type=POSITIVE, default=0.01, show_default=True, help="RK4 step (s)")
@force_opt
@no_learned_opt
@reports_errors
def demo(spec: Path, out: Path, duration: float, dt: float, force: bool,
         no_learned: bool) -> None:
    """Compile SPEC, save it, and roll it out from the posture's rest (or q = 0)."""
    from .apps.demo import run_demo

    _steps(duration, dt)
    for line in run_demo(spec, out, duration, dt, force, no_learned):
        click.echo(line)


def main() -> None:
    warnings.showwarning = _show_warning
    cli(prog_name="treespec")


if __name__ == "__main__":
    main()
