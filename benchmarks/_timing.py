"""Timing variants side by side on a shared, noisy machine.

The variants alternate in short blocks (tens of calls each per round, the order
reversed every other round), so a preemption lands in one round of one variant;
what is reported is the median of the per-round ratios to the first variant, with
its 10th and 90th percentiles.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import time

import numpy as np


def alternate(variants: dict, rounds: int, block: int) -> dict[str, dict[str, float]]:
    """{name: {"s": seconds per call (median of rounds), "ratio", "p10", "p90": the
    per-round ratio to the first variant}} for ``variants`` (name -> a callable making
    one call), alternating in blocks of ``block`` calls for ``rounds`` rounds."""
    for fn in variants.values():  # warm up
        for _ in range(block):
            fn()

    def timed(fn):
        def run() -> float:
            t0 = time.perf_counter()
            for _ in range(block):
                fn()
            return (time.perf_counter() - t0) / block
        return run

    return alternate_timed({k: timed(fn) for k, fn in variants.items()}, rounds)


def alternate_timed(variants: dict, rounds: int) -> dict[str, dict[str, float]]:
    """As :func:`alternate`, for variants that time themselves: each callable runs one
    block (e.g. a program's own timing loop) and returns its seconds per call."""
    times: dict[str, list[float]] = {k: [] for k in variants}
    for r in range(rounds):
        for name in (list(variants) if r % 2 == 0 else list(reversed(variants))):
            times[name].append(variants[name]())
    base = times[next(iter(variants))]
    out = {}
    for name, ts in times.items():
        ratio, p10, p90 = _ratio_stats(ts, base)
        out[name] = {"s": statistics.median(ts), "ratio": ratio, "p10": p10, "p90": p90,
                     "times": ts}
    return out


def _ratio_stats(times: list[float], base: list[float]) -> tuple[float, float, float]:
    """The median, 10th and 90th percentile of the per-round ratios times / base."""
    ratios = [t / b for t, b in zip(times, base, strict=True)]
    p10, p90 = np.percentile(ratios, [10, 90])
    return statistics.median(ratios), float(p10), float(p90)


def pair_ratio(res: dict[str, dict], base: str, name: str) -> tuple[float, float, float]:
    """The median, 10th and 90th percentile of the per-round ratio of ``name`` to ``base``
    in an :func:`alternate_timed` result."""
    return _ratio_stats(res[name]["times"], res[base]["times"])


def arguments(rounds: int, block: int, extra=None) -> tuple[argparse.Namespace, float]:
    """The alternating benchmarks' ``--rounds`` and ``--block`` (defaults given) and any
    ``extra(parser)`` adds, parsed, and the load average before the run."""
    parser = argparse.ArgumentParser()
    parser.add_argument("--rounds", type=int, default=rounds)
    parser.add_argument("--block", type=int, default=block)
    if extra is not None:
        extra(parser)
    return parser.parse_args(), os.getloadavg()[0]


def program_seconds(cmd: list[str]) -> float:
    """Seconds per call that a timing program reports (stdout starting "<ns> ns per call",
    as the exported example's ``--bench`` and the benchmarks' own C harnesses print)."""
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    return float(out.split()[0]) * 1e-9


def example_block(exe, block: int, q) -> float:
    """Seconds per call of one block of ``block`` calls of an exported example at ``q``."""
    return program_seconds([str(exe), "--bench", str(block), *map(str, q)])
