"""Every example validates and compiles; the demo, CLI and saved policies work."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest
from conftest import EXAMPLES, ROOT, tree_from_text

from treespec import load, load_policy
from treespec.cli import cli
from treespec.spec import schema_json


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_example_validates_and_compiles(path, runner, tmp_path):
    first = path.read_text().splitlines()[0]
    assert first == "# yaml-language-server: $schema=../schemas/treespec.schema.json"
    result = runner.invoke(cli, ["validate", str(path)])
    assert result.exit_code == 0, result.output
    assert f"{path}: valid" in result.output
    result = runner.invoke(cli, ["compile", str(path), "-o", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    tree = load(path)
    assert manifest["joint_names"] == tree.robot.joint_names
    assert manifest["spec_sha256"] == tree.source.sha256
    assert [p["name"] for p in manifest["parameters"]] == list(tree.params.items)


def test_schema_file_is_current():
    for path in ("schemas/treespec.schema.json", "treespec/spec/treespec.schema.json"):
        stored = (ROOT / path).read_text()  # the second is what `treespec schema` prints
        assert stored == schema_json(), f"{path} is stale: run `make schema`"


def test_schema_command_prints_schema(runner):
    result = runner.invoke(cli, ["schema"])
    assert result.exit_code == 0
    assert json.loads(result.output)["title"] == "Spec"


def test_examples_satisfy_schema():
    import jsonschema
    import yaml

    schema = json.loads(schema_json())
    for path in EXAMPLES:
        jsonschema.validate(yaml.safe_load(path.read_text()), schema)


def test_make_demo_command(tmp_path):
    """`make demo` runs `treespec demo examples/panda_reach.yaml -o out/demo` (here in a
    temporary folder, the spec from the checkout)."""
    makefile = (ROOT / "Makefile").read_text()
    line = next(x for x in makefile.splitlines() if "treespec demo" in x)
    args = line.split("treespec", 1)[1].split()
    args = [str(ROOT / a) if a.endswith(".yaml") else a for a in args]
    proc = subprocess.run([sys.executable, "-m", "treespec.cli", *args], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "policy 'panda_reach'" in out and "wrote out/demo/" in out
    assert "manifest.json" in out and "policy.casadi" in out
    before, after = map(float, re.search(r"reach: distance to goal ([\d.]+) -> ([\d.]+)",
                                         out).groups())
    assert before > 0.2 and after < 0.01
    # the verdict from the URDF's meshes of every link, not from the policy's spheres
    clear = re.search(r"ball: clear; smallest clearance ([-\d.]+) m \((\w+)\), on the URDF's "
                      r"collision meshes of every link", out)
    assert clear and float(clear.group(1)) > 0.0, out
    assert float(re.search(r"avoid: smallest sphere clearance ([-\d.]+)", out).group(1)) > 0
    assert float(re.search(r"largest step increase (\S+)", out).group(1)) <= 0.0
    assert "next: treespec rollout" in out


def test_the_mesh_check_finds_what_point_barriers_miss(tmp_path):
    """The earlier example guarded only the hand and the finger tips: its rollout drives
    panda_link7's mesh into the ball, and the summary says so."""
    from treespec.apps.demo import start_configuration
    from treespec.apps.rollout import rollout
    from treespec.apps.summary import rollout_summary

    text = (ROOT / "benchmarks" / "panda_reach_points.yaml").read_text().replace(
        "root: {", "scene:\n  ball: {type: sphere, radius: 0.06, position: $obstacle}\nroot: {")
    (tmp_path / "points.yaml").write_text(text)
    tree = load(tmp_path / "points.yaml")
    policy = tree.compile()
    traj = rollout(policy, start_configuration(tree), 6.0, 0.01)
    lines = rollout_summary(tree, policy, traj)
    ball = next(x for x in lines if x.startswith("  ball:"))
    assert ball.startswith("  ball: COLLIDES; smallest clearance -0.01") and "panda_link7" in ball


def test_the_readme_shows_the_first_example_as_it_is():
    readme = (ROOT / "README.md").read_text()
    block = readme.split("```yaml\n", 1)[1].split("```\n", 1)[0]
    assert block == (ROOT / "examples" / "panda_reach.yaml").read_text()


def test_info_and_graph(runner, tmp_path):
    path = ROOT / "examples" / "panda_reach.yaml"
    result = runner.invoke(cli, ["info", str(path)])
    assert result.exit_code == 0
    assert re.search(r"panda_reach_policy\s+│\s+\d+\s+│ q\[7\], params\[6\]\s+│ 7x1",
                     result.output), result.output
    png = tmp_path / "tree.png"
    result = runner.invoke(cli, ["graph", str(path), "-o", str(png)])
    assert result.exit_code == 0, result.output
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_graph_layout_tells_leaf_kinds_apart():
    from treespec.apps.plots import tree_layout

    boxes = tree_layout(load(ROOT / "examples" / "panda_reach.yaml"))
    assert boxes["node:root"][3] == "root"
    assert boxes["leaf:reach"][3] == "fixed"
    assert boxes["leaf:reach"][1] == boxes["node:hand"][1] + 1
    assert "R^3, frame_point" in boxes["node:hand"][2]
    learned = tree_from_text("treespec: 1\nname: x\nrobot: {dof: 2}\nleaves:\n"
                             "  f: {node: root, type: learned, goal: [0, 0]}\n")
    boxes = tree_layout(learned)
    assert boxes["leaf:f"][3] == "learned" and boxes["latent:f"][3] == "latent"
    assert boxes["latent:f"][1] == boxes["leaf:f"][1] + 1


def test_graph_shows_a_collision_leaf_as_one_box_with_its_counts():
    from treespec.apps.plots import tree_layout

    tree = load(ROOT / "examples" / "panda_collision.yaml")
    boxes = tree_layout(tree)
    g = tree.groups["keep_out"]
    assert len(g.pairs) > 200 and len(boxes) == 1 + len(tree.nodes) - 1 + len(tree.leaves)
    assert f"{len(g.spheres)} spheres x {len(g.obstacles)} objects" in boxes["leaf:keep_out"][2]
    assert "R^" + str(3 * len(g.spheres)) in boxes["node:keep_out"][2]


def test_saved_policy_round_trip(tmp_path, rng):
    policy = load(ROOT / "examples" / "panda_reach.yaml").compile()
    policy.save(tmp_path)
    loaded = load_policy(tmp_path)
    for _ in range(20):
        q = rng.uniform(-1, 1, size=7)
        assert np.array_equal(policy(q), loaded(q))
        assert policy.potential(q) == loaded.potential(q)
        z, J = policy.task("hand", q)
        z2, J2 = loaded.task("hand", q)
        assert np.array_equal(z, z2) and np.array_equal(J, J2)
    assert loaded.params.layout() == policy.params.layout()


def test_saved_policy_loads_with_casadi_alone(tmp_path):
    """The serialized function needs no treespec: a fresh interpreter with casadi only."""
    policy = load(ROOT / "examples" / "planar_reach.yaml").compile()
    policy.save(tmp_path)
    code = ("import casadi, sys; f = casadi.Function.load(sys.argv[1]);"
            "print(f.name(), f.size1_in(0), f.size1_in(1))")
    proc = subprocess.run([sys.executable, "-I", "-c", code, str(tmp_path / "policy.casadi")],
                          capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["planar_reach_policy", "3", str(policy.params.size)]


def test_every_field_of_the_schema_is_described():
    """Editors show these descriptions: every property of every model has one."""
    schema = json.loads(schema_json())
    models = {"Spec": schema, **schema["$defs"]}
    missing = [f"{m}.{p}" for m, d in models.items() for p, v in d.get("properties", {}).items()
               if not v.get("description")]
    assert len(models) > 30 and not missing, missing
