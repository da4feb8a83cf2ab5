"""Benchmark: treespec against fabrics on fabrics' Panda scene, exported C and build.

The scene of fabrics' Panda example: a goal for the hand, five links kept off
two sphere obstacles (one sphere per link, at its origin), joint limits. Both
tools export C: fabrics through ``planner.export_as_c`` (CasADi's code of its
whole action), treespec through ``export_c`` (one collision leaf with a
sphere on each of the five links, an attractor, joint limits). Both are built
with ``cc -std=c99 -O2`` and timed alternately in short blocks, one process of
each per round timing ``--block`` calls on its own clock (the order reversed
every other round; the median per-round ratio and its 10th-90th percentile
reported); build time is the wall time from the description to a built binary
(tool plus gcc). Writes the ``bench_fabrics`` block of docs/performance.md.

fabrics pins its own numpy and casadi, so it runs in its own environment:
``python -m venv /tmp/fab && /tmp/fab/bin/pip install fabrics``, then

    python benchmarks/bench_fabrics.py --fabrics-python /tmp/fab/bin/python

(this script runs itself there with ``--fabrics-side DIR`` to build and export
fabrics' planner; that mode imports only fabrics and the standard library).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
Q = [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785]
GOAL = [0.5, 0.2, 0.5]
LINKS = ["panda_link3", "panda_link4", "panda_link5", "panda_link7", "panda_hand"]
OBSTACLES = [([0.5, -0.3, 0.4], 0.1), ([0.2, 0.4, 0.6], 0.1)]
BODY_RADIUS = 0.1

HARNESS = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
typedef long long int ci;
int funs(const double **arg, double **res, ci *iw, double *w, int mem);
ci funs_n_in(void);
ci funs_n_out(void);
const ci *funs_sparsity_in(ci i);
const ci *funs_sparsity_out(ci i);
int funs_work(ci *sz_arg, ci *sz_res, ci *sz_iw, ci *sz_w);
static ci nnz(const ci *sp) { return sp[2] == 1 ? sp[0] * sp[1] : sp[2 + sp[1]]; } /* 1: dense */
int main(int argc, char **argv) {
  ci na, nr, niw, nw, i, k, n = atol(argv[1]), at = 2;
  const double **arg;
  double **res, *w;
  ci *iw;
  struct timespec t0, t1;
  funs_work(&na, &nr, &niw, &nw);
  arg = malloc(sizeof(double *) * (na + 1));
  res = malloc(sizeof(double *) * (nr + 1));
  iw = malloc(sizeof(ci) * (niw + 1));
  w = malloc(sizeof(double) * (nw + 1));
  for (i = 0; i < funs_n_in(); ++i) {
    double *v = malloc(sizeof(double) * (nnz(funs_sparsity_in(i)) + 1));
    for (k = 0; k < nnz(funs_sparsity_in(i)); ++k) v[k] = atof(argv[at++]);
    arg[i] = v;
  }
  for (i = 0; i < funs_n_out(); ++i)
    res[i] = malloc(sizeof(double) * (nnz(funs_sparsity_out(i)) + 1));
  funs(arg, res, iw, w, 0);
  clock_gettime(CLOCK_MONOTONIC, &t0);
  for (k = 0; k < n; ++k) funs(arg, res, iw, w, 0);
  clock_gettime(CLOCK_MONOTONIC, &t1);
  printf("%.1f ns per call, action %g\n", ((t1.tv_sec - t0.tv_sec) * 1e9 +
         (t1.tv_nsec - t0.tv_nsec)) / n, res[0][0]);
  (void) argc;
  return 0;
}
"""


def fabrics_side(folder: Path, urdf: Path) -> None:
    """Build, concretize and export fabrics' planner (run in fabrics' environment)."""
    t0 = time.perf_counter()
    from importlib.metadata import version

    from fabrics.planner.parameterized_planner import ParameterizedFabricPlanner
    from forwardkinematics.urdfFks.generic_urdf_fk import GenericURDFFk
    from mpscenes.goals.goal_composition import GoalComposition

    fk = GenericURDFFk(urdf.read_text(), root_link="panda_link0", end_links=["panda_hand"])
    planner = ParameterizedFabricPlanner(7, fk)
    goal = GoalComposition(name="goal", content_dict={"subgoal0": {
        "weight": 1.0, "is_primary_goal": True, "indices": [0, 1, 2],
        "parent_link": "panda_link0", "child_link": "panda_hand",
        "desired_position": GOAL, "epsilon": 0.05, "type": "staticSubGoal"}})
    limits = [[-2.8973, 2.8973], [-1.7628, 1.7628], [-2.8973, 2.8973], [-3.0718, -0.0698],
              [-2.8973, 2.8973], [-0.0175, 3.7525], [-2.8973, 2.8973]]
    planner.set_components(collision_links=LINKS, goal=goal, number_obstacles=2, limits=limits)
    planner.concretize()
    planner.export_as_c(str(folder / "fabrics.c"))
    f = planner._funs.function()
    values = {"q": Q, "qdot": [0.01] * 7, "x_goal_0": GOAL, "weight_goal_0": [1.0]}
    for i, (pos, r) in enumerate(OBSTACLES):
        values[f"x_obst_{i}"], values[f"radius_obst_{i}"] = pos, [r]
    args = []
    for i in range(f.n_in()):
        name = f.name_in(i)
        given = values.get(name, [BODY_RADIUS] if name.startswith("radius_body") else None)
        if given is None or len(given) != f.numel_in(i):
            raise SystemExit(f"fabrics input {name} ({f.numel_in(i)}): no value")
        args += [repr(float(v)) for v in given]
    (folder / "fabrics.json").write_text(json.dumps({
        "inputs": [f.name_in(i) for i in range(f.n_in())], "args": args,
        "seconds": time.perf_counter() - t0, "instructions": f.n_instructions(),
        "version": version("fabrics")}))


def treespec_spec() -> str:
    bodies = "\n".join(f"  {link}: {{link: {link}, spheres: [{{offset: [0, 0, 0], "
                       f"radius: {BODY_RADIUS}}}]}}" for link in LINKS)
    scene = "\n".join(f"  ball{i}: {{type: sphere, radius: {r}, position: {pos}}}"
                      for i, (pos, r) in enumerate(OBSTACLES))
    return textwrap.dedent(f"""
        treespec: 1
        name: fabscene
        robot:
          urdf: panda
          joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5,
                   panda_joint6, panda_joint7]
          locked: {{panda_finger_joint1: 0.04}}
        nodes:
          hand: {{parent: root, map: {{type: frame_point, frame: panda_hand}}}}
        leaves:
          reach: {{node: hand, type: attractor, goal: {GOAL}}}
          keep_out: {{type: collision, bodies: all, obstacles: all}}
          limits: {{node: root, type: joint_limits}}
        """) + f"bodies:\n{bodies}\nscene:\n{scene}\n"


def gcc(out: Path, *sources: Path) -> float:
    t0 = time.perf_counter()
    proc = subprocess.run(["cc", "-std=c99", "-O2", "-o", str(out), *map(str, sources), "-lm"],
                          capture_output=True, text=True)
    if proc.returncode:
        raise SystemExit(proc.stderr[-2000:])
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fabrics-python", default="/tmp/fab/bin/python")
    ap.add_argument("--fabrics-side", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--urdf", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--rounds", type=int, default=41)
    ap.add_argument("--block", type=int, default=200, help="calls per block")
    args = ap.parse_args()
    if args.fabrics_side:
        fabrics_side(args.fabrics_side, args.urdf)
        return
    from _report import write_block  # the treespec side only (fabrics' has neither)
    from _timing import alternate_timed, program_seconds

    import treespec
    from treespec.tree.robot import robots_dir

    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"# {platform.machine()}, {os.cpu_count()} cores, {time.strftime('%Y-%m-%d %H:%M')}, "
          f"load {load}")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        os.environ["TREESPEC_CACHE"] = str(folder / "cache")
        urdf = robots_dir() / "panda_description" / "urdf" / "panda.urdf"
        t0 = time.perf_counter()
        subprocess.run([args.fabrics_python, __file__, "--fabrics-side", str(folder), "--urdf",
                        str(urdf)], check=True)
        fab_tool = time.perf_counter() - t0
        info = json.loads((folder / "fabrics.json").read_text())
        (folder / "harness.c").write_text(HARNESS)
        fab_gcc = gcc(folder / "fab", folder / "harness.c", folder / "fabrics.c")
        fab_kb = (folder / "fabrics.c").stat().st_size / 1024
        (folder / "spec.yaml").write_text(treespec_spec())
        t0 = time.perf_counter()
        tree = treespec.load(folder / "spec.yaml")
        tree.compile(native=False).export_c(folder / "c", build=False)
        ts_tool = time.perf_counter() - t0
        ts_gcc = gcc(folder / "ts", folder / "c" / "example_main.c", folder / "c" / "fabscene.c")
        ts_kb = (folder / "c" / "fabscene.c").stat().st_size / 1024
        fab_cmd = [str(folder / "fab"), str(args.block), *info["args"]]
        ts_cmd = [str(folder / "ts"), "--bench", str(args.block), *map(str, Q)]
        res = alternate_timed({"fabrics": lambda: program_seconds(fab_cmd),
                               "treespec": lambda: program_seconds(ts_cmd)}, args.rounds)
    fab, ts = res["fabrics"], res["treespec"]
    build = (ts_tool + ts_gcc) / (fab_tool + fab_gcc)
    rows = [
        "| | fabrics | treespec | ratio (goal <= 0.2) |", "|---|---|---|---|",
        f"| C per call (median of rounds) | {fab['s'] * 1e6:.2f} us | {ts['s'] * 1e6:.2f} us "
        f"| {ts['ratio']:.3f} ({ts['p10']:.3f}-{ts['p90']:.3f}) |",
        f"| build: tool + gcc | {fab_tool:.1f} s + {fab_gcc:.1f} s | {ts_tool:.1f} s + "
        f"{ts_gcc:.1f} s | {build:.3f} |",
        f"| C size | {fab_kb:,.0f} kB ({info['instructions']:,} instructions) | "
        f"{ts_kb:,.0f} kB ({len(tree.groups['keep_out'].pairs)} body-obstacle pairs) | |"]
    print("\n".join(rows))
    block = (f"`python benchmarks/bench_fabrics.py --rounds {args.rounds} --block {args.block}` "
             f"on {platform.machine()}, {os.cpu_count()} cores, "
             f"{time.strftime('%Y-%m-%d %H:%M')}, load average {load} (before) / "
             f"{' '.join(f'{x:.2f}' for x in os.getloadavg())} (after); fabrics "
             f"{info.get('version', '')} in its own environment. Ratios treespec / fabrics: "
             "per call the median of per-round ratios (10th-90th percentile), the build "
             "one run each.\n\n" + "\n".join(rows))
    write_block(ROOT / "docs" / "performance.md", "bench_fabrics", block, "Performance")


if __name__ == "__main__":
    sys.exit(main())
