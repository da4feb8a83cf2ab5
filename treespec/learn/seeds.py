"""``train.seeds``: train several seeds and keep the one whose rollouts do best.

A training's outcome depends on its seed (the validation split and the order of the
batches) in a way the validation loss does not show: on LASA one seed in three let the
rollouts of a shape drift off it, each a little inward, with a velocity fit as good as
the other seeds' (docs/results-lasa.md). With ``seeds: K`` a run trains the seeds
``seed`` .. ``seed + K - 1`` and keeps the candidate whose Euler rollouts of the whole
policy, from each demonstration's first state, stay closest to the demonstrations (the
mean squared distance at the same times, :func:`rollout_phase.rollout_error`); for trees
that cannot be rolled out in torch (hand-designed leaves, nodes that are not affine in
the joints), the lowest validation loss.

The candidates train side by side, one worker process per core with one torch thread
each (this process trains its share too): their steps are small and bound by the cost
of each operation, not by arithmetic, so two one-thread trainings on two cores took
about as long as one two-thread training (1.08x on LASA). The tree and the data reach
the workers through multiprocessing, in memory, from this process; the weights come back
as the candidates' safetensors files, which this process reads like any other.
"""

from __future__ import annotations

import atexit
import csv
import multiprocessing
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import replace
from pathlib import Path

from ..errors import TreespecError
from ..files import write_mark
from ._torch import torch
from .data import build_training_data
from .demos import load_spec_demos

_POOLS: dict[tuple[int, int], ProcessPoolExecutor] = {}  # (processes, threads) -> pool


def _init_worker(threads: int) -> None:
    torch.set_num_threads(threads)


def _pool(processes: int, threads: int) -> ProcessPoolExecutor:
    """A pool of ``processes`` workers with ``threads`` torch threads each, kept for the
    next run (a worker's first training loads the compiled steps: seconds). The workers
    start here, with the calling script hidden from them: a fresh ("spawn") worker
    otherwise runs the main module again, and a script without a ``__main__`` guard
    would train again in each of them. They need nothing from it: what they run and
    receive is treespec's."""
    key = (processes, threads)
    if key not in _POOLS:
        pool = ProcessPoolExecutor(processes, multiprocessing.get_context("spawn"),
                                   initializer=_init_worker, initargs=(threads,))
        main = sys.modules["__main__"]
        saved: dict[str, object] = {k: main.__dict__[k] for k in ("__file__", "__spec__")
                                    if k in main.__dict__}
        try:
            main.__dict__.pop("__file__", None)
            main.__spec__ = None
            list(pool.map(_started, range(processes)))  # every worker up before restoring
        finally:
            main.__dict__.pop("__spec__", None)
            main.__dict__.update(saved)
        _POOLS[key] = pool
    return _POOLS[key]


def _started(_: int) -> int:
    return os.getpid()


@atexit.register
def _close_pools() -> None:
    for pool in _POOLS.values():
        pool.shutdown(cancel_futures=True)
    _POOLS.clear()


def _train_one(train, tree, data, out: Path, config):
    """One candidate through ``train`` (learn.train.train, which hands itself over: this
    module imports nothing of it), in a worker or here: its TrainResult without the
    snapshots (weights reach the caller as files only)."""
    result = train(tree, None, out, config, data=data)
    return replace(result, snapshots=[])


def worker_count(config, n: int) -> int:
    """The processes that train ``n`` seeds under ``config``: one per core (or
    ``config.workers``), at most ``n``; one off the CPU."""
    if config.device != "cpu":
        return 1  # one device: the candidates one after another
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else \
        (os.cpu_count() or 1)
    return max(1, min(n, config.workers if config.workers else cores))


def _score(result) -> tuple[float, float]:
    error = result.rollout_error
    return (error if error is not None else float("inf"), result.best_validation)


def train_seeds(train, clear, tree, demos_path, out, config, data=None):
    """Train ``config.seeds`` candidates (seeds ``config.seed`` + 0, 1, ...) with ``train``
    (learn.train.train; ``clear`` removes an earlier run's files from ``out``), copy the
    chosen one's files into ``out`` and list every candidate in ``out``/seeds.csv; the
    chosen TrainResult, its ``candidates`` set and ``seconds`` the whole run's."""
    t0 = time.perf_counter()
    if config.snapshot_every:
        raise TreespecError("selecting among snapshots (--select-starts) trains one seed; "
                            f"this spec trains {config.seeds} (train.seeds): set seeds: 1")
    if data is None:
        if demos_path is None:
            raise TreespecError("train: no demonstrations (neither a file nor data)")
        data = build_training_data(tree, load_spec_demos(tree, demos_path))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_mark(out, "treespec train")
    clear(out)
    seeds = [config.seed + i for i in range(config.seeds)]
    workers = worker_count(config, len(seeds))
    threads = max(1, config.threads // workers)  # each process's share
    configs = [replace(config, seed=s, seeds=1, progress=False, workers=None, threads=threads)
               for s in seeds]
    with tempfile.TemporaryDirectory(prefix=".part-seeds-", dir=out) as tmp:
        dirs = [Path(tmp) / f"seed-{s}" for s in seeds]
        mine = list(range(0, len(seeds), workers))  # this process's share
        futures = {}
        if workers > 1:
            pool = _pool(workers - 1, threads)
            futures = {i: pool.submit(_train_one, train, tree, data, dirs[i],
                                       configs[i])
                       for i in range(len(seeds)) if i not in mine}
        results: dict = {}  # index -> TrainResult, or the TreespecError that ended it
        before = torch.get_num_threads()
        torch.set_num_threads(threads)
        try:
            for i in mine:
                try:
                    results[i] = _train_one(train, tree, data, dirs[i], configs[i])
                except TreespecError as exc:  # this seed diverged: the others may not
                    results[i] = exc
        finally:
            torch.set_num_threads(before)
        for i, future in futures.items():
            try:
                results[i] = future.result()
            except TreespecError as exc:
                results[i] = exc
            except BrokenProcessPool:
                _POOLS.pop((workers - 1, threads), None)
                raise TreespecError(f"train.seeds: the worker process training seed "
                                    f"{seeds[i]} ended abruptly (out of memory?); try "
                                    "--workers 1 (the seeds one after another)") from None
        done = [i for i in sorted(results) if not isinstance(results[i], Exception)]
        if not done:
            raise TreespecError(f"train.seeds: every seed failed; seed {seeds[0]}: "
                                f"{results[0]}")
        best = min(done, key=lambda i: (*_score(results[i]), seeds[i]))
        for path in dirs[best].iterdir():
            if path.is_file():
                os.replace(path, out / path.name)
    _write_candidates(out / "seeds.csv", seeds, results, best)
    write_mark(out, "treespec train")
    chosen = results[best]
    return replace(chosen, weights=out / chosen.weights.name,
                   seconds=time.perf_counter() - t0,
                   candidates=[(seeds[i], results[i].rollout_error,
                                results[i].best_validation, results[i].seconds)
                               for i in done])


def _write_candidates(path: Path, seeds, results, best: int) -> None:
    tmp = path.with_name(f".{path.name}.part")
    with tmp.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["seed", "rollout_error", "best_validation", "seconds", "chosen", "failed"])
        for i, s in enumerate(seeds):
            r = results[i]
            if isinstance(r, Exception):
                w.writerow([s, "", "", "", 0, str(r)])
                continue
            w.writerow([s, "" if r.rollout_error is None else r.rollout_error,
                        r.best_validation, r.seconds, int(i == best), ""])
    os.replace(tmp, path)

