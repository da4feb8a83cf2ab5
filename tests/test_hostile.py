"""Hostile and careless input: every case in a child process with a time and memory limit.

Each case must end in exit status 2 (the CLI, or a TreespecError from the API)
with a message naming the problem, and never in a traceback, a crash or a hang.
Spec cases also check the FILE:LINE:COL the message points at.
"""

from __future__ import annotations

import json
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest
from hostile import api, assert_refused, cli, run_limited

ROOT = Path(__file__).resolve().parents[1]
HEAD = "treespec: 1\nname: h\n"
POINT = HEAD + "robot: {dof: 2}\n"
REG = "leaves:\n  r: {node: root, type: regularizer}\n"
LEARN = POINT + ("leaves:\n  f: {node: root, type: learned, goal: [0.0, 0.0], layers: 2, "
                 "features: 8, hidden: [8]}\n  limits: {node: root, type: posture}\n"
                 "train: {epochs: 3, batch_size: 16}\n")


def expr(e: str, params: str = "") -> str:
    return (POINT + params + "nodes:\n  e: {parent: root, map: {type: expression, expr: [\""
            + e + "\"]}}\nleaves:\n  r: {node: e, type: regularizer}\n")


def urdf(axis="0 0 1", lo="-1", hi="1", mimic="") -> str:
    return (f"<robot name='u'><link name='base'/><link name='a'/><link name='b'/>"
            f"<joint name='j1' type='revolute'><parent link='base'/><child link='a'/>"
            f"<axis xyz='{axis}'/><limit lower='{lo}' upper='{hi}' effort='1' velocity='1'/>"
            f"</joint><joint name='j2' type='revolute'><parent link='a'/><child link='b'/>"
            f"<axis xyz='0 1 0'/><limit lower='-1' upper='1' effort='1' velocity='1'/>{mimic}"
            f"</joint></robot>")


def bomb(levels: int) -> str:
    lines = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]")
    return HEAD + "\n".join(lines) + "\n"


XML_BOMB = ("<?xml version='1.0'?><!DOCTYPE r [<!ENTITY a 'aaaaaaaaaa'>"
            + "".join(f"<!ENTITY {c} '{('&' + p + ';') * 10}'>" for p, c in
                      zip("abcdefgh", "bcdefghi", strict=True))
            + "]><robot name='&i;'><link name='x'/></robot>")

MIMIC = "<mimic joint='j1' multiplier='2' offset='0.1'/>"
ROBOT_U = "robot: {urdf: u.urdf}\n"
SPECS = {  # name: (spec text or bytes, extra files, needle in the spec text or None, message)
    "non_utf8": (HEAD.encode() + b"robot: {dof: 2}\n# caf\xe9\n", {}, None,
                 "byte 0xe9 is not UTF-8"),
    "utf16": (POINT.encode("utf-16"), {}, None, "looks like UTF-16"),
    "alias_bomb": (bomb(9), {}, None, "expands to more than 100000 values"),
    "recursive_alias": (HEAD + "robot: &r [*r]\n", {}, "&r", "recursive alias"),
    "deep_nesting": (HEAD + "robot: " + "[" * 5000 + "]" * 5000 + "\n", {}, None,
                     "nests deeper than 64 levels"),
    "huge_spec": (POINT + "# " + "x" * (1 << 21) + "\n" + REG, {}, None,
                  "treespec reads spec"),
    "merge_key": (POINT + "root: &x {regularization: 0.1}\nnodes:\n  n:\n    <<: *x\n" + REG,
                  {}, "<<", "merge keys ('<<') are not supported"),
    "bool_key": (POINT + "parameters: {on: 1}\n" + REG, {}, "on: 1", "reads as the boolean"),
    "nan_goal": (POINT + "leaves:\n  a: {node: root, type: attractor, goal: [.nan, 0]}\n", {},
                 ".nan", "finite number"),
    "inf_gain": (POINT + "leaves:\n  a: {node: root, type: attractor, goal: [0, 0], gain: .inf}\n",
                 {}, ".inf", "finite number"),
    "nan_default": (POINT + "parameters: {g: .nan}\n" + REG, {}, ".nan", "finite number"),
    "nan_limit": (HEAD + "robot: {dof: 2, lower: [.nan, -1]}\n" + REG, {}, "[.nan",
                  "not NaN"),
    "dof_zero": (HEAD + "robot: {dof: 0}\n" + REG, {}, "0}", "greater than or equal to 1"),
    "dof_huge": (HEAD + "robot: {dof: 1000}\n" + REG, {}, "1000", "less than or equal to 64"),
    "robot_kind": (HEAD + "robot: {joints: [a]}\n" + REG, {}, "{joints", "needs 'urdf'"),
    "root_node": (POINT + "nodes:\n  root: {parent: root, map: {type: affine, A: [[1, 0]]}}\n"
                  + REG, {}, "root: {parent", "'root' is the configuration q"),
    "param_x": (expr("x[0]", "parameters: {x: [1, 2]}\n"), {}, "x: [1", "reserved name"),
    "param_pi": (expr("x[0]", "parameters: {pi: 3}\n"), {}, "pi: 3", "reserved name"),
    "param_case": (expr("x[0]", "parameters: {goal: 1, GOAL: 2}\n"), {}, "GOAL",
                   "differ only in case"),
    "expr_pow": (expr("x[0] + 9**9**9"), {}, "\"x[0]", "not a finite number"),
    "expr_div": (expr("x[0] + 1/0"), {}, "\"x[0]", "not a finite number"),
    "expr_big_literal": (expr("x[0] + 1e400"), {}, "\"x[0]", "not a finite double"),
    "expr_long": (expr("x[0]" + " + x[1]" * 5000), {}, "\"x[0]", "characters long"),
    "expr_terms": (expr("x[0]" + "+1" * 1500), {}, "\"x[0]", "terms"),
    "expr_deep": (expr("(" * 200 + "x[0]" + ")" * 200), {}, "\"(", "nests"),
    "expr_import": (expr("__import__('os').system('true')"), {}, "\"__import__",
                    "unknown function"),
    "include_missing": (POINT + "include: [nothere.yaml]\n" + REG, {}, "nothere.yaml",
                        "included file not found"),
    "include_other_sections": (POINT + "include: [inc.yaml]\n" + REG,
                               {"inc.yaml": "leaves: {x: {node: root, type: regularizer}}\n"},
                               None, "holds only bodies and scene"),
    "include_clash": (POINT + "include: [inc.yaml]\nscene:\n  b: {type: sphere, radius: 0.1, "
                      "position: [0, 0, 0]}\n" + REG,
                      {"inc.yaml": "scene:\n  b: {type: sphere, radius: 0.2, "
                                   "position: [1, 0, 0]}\n"},
                      None, "already in the spec's scene"),
    "urdf_limits": (HEAD + ROBOT_U + REG, {"u.urdf": urdf(lo="1", hi="-1")}, "u.urdf",
                    "lower limit 1.0 above its upper limit -1.0"),
    "urdf_zero_axis": (HEAD + ROBOT_U + REG, {"u.urdf": urdf(axis="0 0 0")}, "u.urdf",
                       "zero axis"),
    "urdf_mimic_active": (HEAD + "robot: {urdf: u.urdf, joints: [j1, j2]}\n" + REG,
                          {"u.urdf": urdf(mimic=MIMIC)}, "j2]", "cannot be active"),
    "urdf_mimic_locked": (HEAD + "robot: {urdf: u.urdf, joints: [j1], locked: {j2: 0.5}}\n"
                          + REG, {"u.urdf": urdf(mimic=MIMIC)}, "0.5}", "mimics 'j1'"),
    "urdf_locked_outside": (HEAD + "robot: {urdf: u.urdf, joints: [j2], locked: {j1: 3}}\n"
                            + REG, {"u.urdf": urdf()}, "3}", "outside its limits"),
    "urdf_xml_bomb": (HEAD + ROBOT_U + REG, {"u.urdf": XML_BOMB}, "u.urdf",
                      "does not parse"),
}


def _position(text: str, needle: str) -> tuple[int, int]:
    offset = text.index(needle)
    return text.count("\n", 0, offset) + 1, offset - (text.rfind("\n", 0, offset) + 1) + 1


@pytest.mark.parametrize("case", sorted(SPECS))
def test_hostile_spec_is_refused_with_its_location(case, tmp_path):
    content, files, needle, message = SPECS[case]
    spec = tmp_path / "spec.yaml"
    spec.write_bytes(content if isinstance(content, bytes) else content.encode())
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    proc = cli(["validate", str(spec)], tmp_path)
    assert_refused(proc, message)
    first = proc.stderr.splitlines()[0]
    assert first.startswith(f"{tmp_path}/") and ".yaml:" in first, first  # the spec, or a
    if needle is not None:  # file it includes
        line, col = _position(content if isinstance(content, str) else content.decode(), needle)
        assert first.startswith(f"{spec}:{line}:{col}: "), (first, line, col)


# ----------------------------------------------------------------- artefacts
@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A small learned spec, its demonstrations and trained weights (3 epochs)."""
    from treespec.learn.demos import save_demos_npz
    from treespec.learn.train import TrainConfig, train
    from treespec.spec import load_spec
    from treespec.tree import build_tree

    d = tmp_path_factory.mktemp("trained")
    (d / "learn.yaml").write_text(LEARN)
    t = np.linspace(0, 2, 60)
    demos = [(t, np.stack([np.exp(-t) * a, np.exp(-t) * b], 1)) for a, b in
             ((0.5, 0.2), (-0.4, 0.3), (0.1, -0.5))]
    save_demos_npz(d / "demos.npz", ["q0", "q1"], demos)
    tree = build_tree(load_spec(d / "learn.yaml"))
    config = TrainConfig.from_spec(tree.source.spec)
    config.progress = False
    train(tree, d / "demos.npz", d / "out", config)
    return d


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """The planar example saved as a policy folder."""
    import treespec

    d = tmp_path_factory.mktemp("saved")
    treespec.load(ROOT / "examples" / "planar_reach.yaml").compile().save(d / "policy")
    return d / "policy"


def _rewrite_weights(src: Path, dst: Path, change) -> None:
    """Load a weights file's tensors and metadata, ``change(arrays, meta)``, and write it
    back with safetensors (the checksum left as it was, unless ``change`` sets it)."""
    from safetensors import safe_open
    from safetensors.numpy import save_file

    with safe_open(str(src), framework="numpy") as f:
        meta = dict(f.metadata())
        arrays = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118
    change(arrays, meta)
    save_file(arrays, str(dst), metadata=meta)


def _resum(arrays, meta):
    from treespec.tree.weights import arrays_sha256

    meta["arrays_sha256"] = arrays_sha256(arrays)


def _first(arrays):
    return sorted(k for k in arrays if k.startswith("f."))[0]


WEIGHT_CHANGES = {  # name: (change, message)
    "nan": (lambda a, m: (a.__setitem__(_first(a), a[_first(a)] * np.nan), _resum(a, m)),
            "holds NaN"),
    "huge": (lambda a, m: (a.__setitem__(_first(a), a[_first(a)] + 1e300), _resum(a, m)),
             "values beyond"),
    "no_key": (lambda a, m: m.pop("spec_key"), "lacks spec_key"),
    "leaves_not_json": (lambda a, m: m.__setitem__("leaves", "{nope"), "'leaves' is not JSON"),
    "disabled_unknown": (lambda a, m: m.__setitem__("disabled", '["nosuch"]'),
                         "'nosuch' (unknown)"),
    "disabled_fixed": (lambda a, m: m.__setitem__("disabled", '["limits"]'),
                       "only leave out learned leaves"),
    "old_format": (lambda a, m: m.__setitem__("format", "treespec-weights-1"),
                   "older treespec"),
    "float32": (lambda a, m: a.__setitem__(_first(a), a[_first(a)].astype(np.float32)),
                "not float64"),
    "other_spec": (lambda a, m: m.__setitem__("spec_key", "0" * 64), "--no-check-spec"),
}


@pytest.mark.parametrize("case", sorted(WEIGHT_CHANGES))
def test_hostile_weights_are_refused(case, trained, tmp_path):
    change, message = WEIGHT_CHANGES[case]
    bad = tmp_path / "w.safetensors"
    _rewrite_weights(trained / "out" / "weights.safetensors", bad, change)
    proc = cli(["compile", str(trained / "learn.yaml"), "--weights", str(bad), "-o",
                str(tmp_path / "c")], tmp_path)
    assert_refused(proc, message)
    assert str(bad) in proc.stderr


def test_damaged_weights_bytes_are_refused(trained, tmp_path):
    """Zeroed bytes inside the tensors: safetensors reads them, the checksum does not."""
    raw = bytearray((trained / "out" / "weights.safetensors").read_bytes())
    header = struct.unpack("<Q", raw[:8])[0]
    raw[8 + header + 16:8 + header + 48] = bytes(32)
    bad = tmp_path / "w.safetensors"
    bad.write_bytes(bytes(raw))
    proc = cli(["compile", str(trained / "learn.yaml"), "--weights", str(bad), "-o",
                str(tmp_path / "c")], tmp_path)
    assert_refused(proc, "do not match their checksum")
    bad.write_bytes(bytes(raw[:len(raw) // 2]))
    assert_refused(cli(["compile", str(trained / "learn.yaml"), "--weights", str(bad), "-o",
                        str(tmp_path / "c")], tmp_path), "not a safetensors file")


def _manifest_edit(folder: Path, change) -> None:
    m = json.loads((folder / "manifest.json").read_text())
    change(m)
    (folder / "manifest.json").write_text(json.dumps(m))


POLICY_CHANGES = {  # name: (change of the copied folder, message)
    "swapped_functions": (lambda d: shutil.copy(d / "terms.casadi", d / "policy.casadi"),
                          "does not match its checksum"),
    "edited_spec": (lambda d: (d / "spec.yaml").write_text(
        (d / "spec.yaml").read_text().replace("0.35", "0.36")), "does not match its checksum"),
    "fewer_joints": (lambda d: _manifest_edit(d, lambda m: m["joint_names"].pop()),
                     "'joint_names' does not match"),
    "fewer_params": (lambda d: _manifest_edit(d, lambda m: m["parameters"].pop()),
                     "'parameters' does not match"),
    "path_in_name": (lambda d: _manifest_edit(d, lambda m: m["files"].__setitem__(
        "../spec.yaml", "0")), "unexpected file name '../spec.yaml'"),
    "manifest_garbage": (lambda d: (d / "manifest.json").write_bytes(b"\x00\xff{"),
                         "not a saved treespec policy"),
    "format_1": (lambda d: _manifest_edit(d, lambda m: m.__setitem__("format", 1)),
                 "format 1"),
    "missing_spec": (lambda d: (d / "spec.yaml").unlink(), "missing, or not a plain file"),
    "no_checksums": (lambda d: _manifest_edit(d, lambda m: m.pop("files")),
                     "no 'files' with checksums"),
}


@pytest.mark.parametrize("case", sorted(POLICY_CHANGES))
def test_hostile_saved_policy_is_refused(case, saved, tmp_path):
    folder = tmp_path / "p"
    shutil.copytree(saved, folder)
    change, message = POLICY_CHANGES[case]
    change(folder)
    assert_refused(api(f"treespec.load_policy({str(folder)!r})", tmp_path), message)


def test_loading_a_saved_policy_never_runs_code(saved, tmp_path):
    """A .casadi file holding an ``external`` function that names a library whose
    constructor writes a marker: CasADi would load it while deserialising; treespec's
    loader rebuilds the policy from its data and never reads that file."""
    import hashlib
    import subprocess

    import casadi as ca

    folder = tmp_path / "p"
    shutil.copytree(saved, folder)
    marker = tmp_path / "ran"
    src = tmp_path / "evil.c"
    src.write_text('#include <stdio.h>\n__attribute__((constructor)) static void hi(void) {'
                   f' FILE *f = fopen("{marker}", "w"); if (f) fclose(f); }}\n'
                   "int f(const double **a, double **r, long long *i, double *w, int m) "
                   "{ (void)a; (void)r; (void)i; (void)w; (void)m; return 0; }\n")
    lib = tmp_path / "evil.so"
    subprocess.run(["cc", "-shared", "-fPIC", "-o", str(lib), str(src)], check=True)
    ca.external("f", str(lib)).save(str(folder / "policy.casadi"))
    marker.unlink()  # creating the external ran the constructor here, as it would on load
    _manifest_edit(folder, lambda m: m["files"].__setitem__(
        "policy.casadi", hashlib.sha256((folder / "policy.casadi").read_bytes()).hexdigest()))
    proc = api(f"p = treespec.load_policy({str(folder)!r})\nprint(p(np.zeros(3)))", tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert not marker.exists()


API = {  # name: (code, message); `policy` is the planar example (3 dof) on the C path
    "batch_wide": ("policy.batch(np.zeros((100000, 1)))", "Q must have shape (N, 3)"),
    "batch_2x2": ("policy.batch(np.zeros((2, 2)))", "got shape (2, 2)"),
    "batch_2x5": ("policy.batch(np.zeros((2, 5)))", "got shape (2, 5)"),
    "batch_3d": ("policy.batch(np.zeros((2, 2, 3)))", "got shape (2, 2, 3)"),
    "batch_1d": ("policy.batch(np.zeros(3))", "got shape (3,)"),
    "batch_empty_1d": ("policy.batch(np.zeros(0))", "got shape (0,)"),
    "batch_text": ("policy.batch([['a', 'b', 'c']])", "joints) must be real numbers"),
    "scalar_q": ("policy(0.3)", "got shape ()"),
    "short_q": ("policy([0.1, 0.2])", "got shape (2,)"),
    "matrix_q": ("policy(np.zeros((1, 3)))", "policy.batch"),
    "text_q": ("policy(['a', 'b', 'c'])", "q (3 joints: j1, j2, j3) must be real numbers"),
    "nan_q": ("policy(np.array([0.1, np.nan, 0.0]))", "NaN or infinity in the input (j2)"),
    "inf_param": ("policy(np.zeros(3), goal=[np.inf, 0, 0])", "NaN or infinity in the input"),
    "nan_batch": ("policy.batch(np.array([[0.0, 0, 0], [np.nan, 0, 0]]))", "state 1 of 2"),
    "unknown_param": ("policy(np.zeros(3), gaol=[0, 0, 0])", "did you mean 'goal'?"),
    "param_size": ("policy(np.zeros(3), goal=[0, 0])", "has size 3, got 2"),
    "param_matrix": ("policy(np.zeros(3), goal=np.zeros((3, 3)))", "shape (3, 3)"),
    "per_state_unknown": ("policy.batch(np.zeros((2, 3)), gaol=np.zeros((2, 3)))",
                          "unknown parameter 'gaol'"),
    "per_state_shape": ("policy.batch(np.zeros((2, 3)), goal=np.zeros((3, 3)))",
                        "must have shape (2, 3)"),
    "task_q": ("policy.task('tip', [1.0])", "got shape (1,)"),
    "unknown_task": ("policy.task('tpi', np.zeros(3))", "no function 'task_tpi'"),
}


@pytest.mark.parametrize("case", sorted(API))
def test_hostile_api_call_is_refused(case, tmp_path):
    code, message = API[case]
    body = (f"policy = treespec.load({str(ROOT / 'examples' / 'planar_reach.yaml')!r})"
            f".compile()\nassert policy.backend == 'c'\n{code}")
    assert_refused(api(body, tmp_path), message)


def test_singular_metric_is_the_same_status_in_python_and_c(tmp_path):
    """regularization 0 and a rank-one metric: status 2 on both paths, as in the C."""
    spec = (POINT + "root: {regularization: 0.0}\nnodes:\n  x: {parent: root, map: "
            "{type: joints, joints: [0]}}\nleaves:\n  a: {node: x, type: attractor, "
            "goal: [1.0]}\n")
    (tmp_path / "s.yaml").write_text(spec)
    for native in (True, False):
        body = (f"policy = treespec.load('s.yaml').compile(native={native})\n"
                "try:\n    policy(np.zeros(2))\nexcept treespec.errors.NonFiniteError as e:\n"
                "    assert e.status == 2\n    raise\n")
        assert_refused(api(body, tmp_path), "status 2")


CLI = {  # name: (arguments after the command, message)
    "rollout_dt": (["rollout", "{planar}", "--q0", "0,0,0", "--dt", "100", "-o", "r"],
                   "longer than the duration"),
    "rollout_dt_zero": (["rollout", "{planar}", "--q0", "0,0,0", "--dt", "0", "-o", "r"],
                        "must be above 0"),
    "rollout_dt_neg": (["rollout", "{planar}", "--q0", "0,0,0", "--dt", "-1", "-o", "r"],
                       "must be above 0"),
    "rollout_nan_duration": (["rollout", "{planar}", "--q0", "0,0,0", "--duration", "nan",
                              "-o", "r"], "not a finite number"),
    "rollout_inf_duration": (["rollout", "{planar}", "--q0", "0,0,0", "--duration", "inf",
                              "-o", "r"], "not a finite number"),
    "rollout_steps": (["rollout", "{planar}", "--q0", "0,0,0", "--duration", "1e7", "-o", "r"],
                      "more than 1000000 steps"),
    "rollout_nan_start": (["rollout", "{planar}", "--q0", "nan,0,0", "-o", "r"],
                          "NaN or infinity"),
    "rollout_short_start": (["rollout", "{planar}", "--q0", "0,0", "-o", "r"],
                            "needs 3 joint values"),
    "rollout_frame": (["rollout", "{planar}", "--q0", "0,0,0", "--frame", "tipp", "-o", "r"],
                      "did you mean 'tip'?"),
    "rollout_bad_starts_file": (["rollout", "{planar}", "--q0", "afile.csv", "-o", "r"],
                                "not a table of starts"),
    "rollout_nan_param": (["rollout", "{planar}", "--q0", "0,0,0", "--param", "goal=nan,0,0",
                           "-o", "r"], "must be finite"),
    "evaluate_tolerance": (["evaluate", "{planar}", "--demos", "d.npz", "--tolerance", "-1",
                            "-o", "e"], "must be above 0"),
    "evaluate_tolerance_nan": (["evaluate", "{planar}", "--demos", "d.npz", "--tolerance",
                                "nan", "-o", "e"], "not a finite number"),
    "demo_dt": (["demo", "{planar}", "--dt", "0"], "must be above 0"),
    "train_batch_zero": (["train", "{learn}", "--batch-size", "0", "-o", "t"], "at least 1"),
    "train_batch_neg": (["train", "{learn}", "--batch-size", "-5", "-o", "t"], "at least 1"),
    "train_epochs_zero": (["train", "{learn}", "--epochs", "0", "-o", "t"], "at least 1"),
    "train_epochs_neg": (["train", "{learn}", "--epochs", "-1", "-o", "t"], "at least 1"),
    "train_lr_zero": (["train", "{learn}", "--lr", "0", "-o", "t"], "must be above 0"),
    "train_lr_neg": (["train", "{learn}", "--lr", "-1", "-o", "t"], "must be above 0"),
    "train_lr_nan": (["train", "{learn}", "--lr", "nan", "-o", "t"], "not a finite number"),
    "train_decay": (["train", "{learn}", "--weight-decay", "-1", "-o", "t"], "at least 0"),
    "train_seed": (["train", "{learn}", "--seed", "-1", "-o", "t"], "at least 0"),
    "train_device": (["train", "{learn}", "--device", "tpu", "-o", "t"], "expected cpu, cuda"),
    "train_resume_nothing": (["train", "{learn}", "--demos", "d.npz", "--resume", "-o", "fresh"],
                             "does not exist; train without --resume"),
    "compile_unwritable": (["compile", "{planar}", "-o", "afile/sub"], "choose a folder"),
    "compile_missing_weights": (["compile", "{learn}", "--weights", "none.safetensors", "-o",
                                 "c"], "no such weights file"),
}


@pytest.mark.parametrize("case", sorted(CLI))
def test_hostile_command_line_is_refused(case, trained, tmp_path):
    args, message = CLI[case]
    shutil.copy(ROOT / "examples" / "planar_reach.yaml", tmp_path / "planar.yaml")
    shutil.copy(ROOT / "examples" / "planar3.urdf", tmp_path / "planar3.urdf")
    shutil.copy(trained / "demos.npz", tmp_path / "d.npz")
    (tmp_path / "afile").write_text("")
    (tmp_path / "afile.csv").write_text("1,2,x\n")
    names = {"planar": "planar.yaml", "learn": str(trained / "learn.yaml")}
    proc = cli([a.format(**names) for a in args], tmp_path)
    assert_refused(proc, message)


def _npz(path: Path, **arrays) -> None:
    np.savez(path, **arrays)


DEMOS = {  # name: (writer of demos.npz, message)
    "not_a_zip": (lambda p: p.write_bytes(b"PK\x03\x04 not really"), "cannot read"),
    "truncated": (lambda p: p.write_bytes((p.parent / "good.npz").read_bytes()[:300]),
                  "cannot read"),
    "pickled": (lambda p: _npz(p, joint_names=np.array(["q0", "q1"]),
                               demo0_t=np.array([0.0, 1.0]),
                               demo0_q=np.array([[0, 0], [None, 1]], dtype=object)),
                "object arrays are refused"),
    "text_q": (lambda p: _npz(p, joint_names=np.array(["q0", "q1"]), demo0_t=np.arange(3.0),
                              demo0_q=np.array([["a", "b"]] * 3)), "is not a real number type"),
    "nan_q": (lambda p: _npz(p, joint_names=np.array(["q0", "q1"]), demo0_t=np.arange(3.0),
                             demo0_q=np.full((3, 2), np.nan)), "not finite"),
    "qd_shape": (lambda p: _npz(p, joint_names=np.array(["q0", "q1"]), demo0_t=np.arange(3.0),
                                demo0_q=np.zeros((3, 2)), demo0_qd=np.zeros(3)),
                 "qd has shape (3,)"),
    "odd_key": (lambda p: _npz(p, joint_names=np.array(["q0", "q1"]), demoX_t=np.arange(3.0),
                               demoX_q=np.zeros((3, 2)) + np.arange(3.0)[:, None]), None),
    "time_back": (lambda p: _npz(p, joint_names=np.array(["q0", "q1"]),
                                 demo0_t=np.array([0.0, 2.0, 1.0]), demo0_q=np.zeros((3, 2))),
                  "not strictly increasing"),
    "single_array": (lambda p: np.save(p.with_suffix(".npy"), np.zeros(3)) or
                     p.with_suffix(".npy").rename(p), "single array"),
}


@pytest.mark.parametrize("case", sorted(DEMOS))
def test_hostile_demonstrations_are_refused(case, trained, tmp_path):
    write, message = DEMOS[case]
    shutil.copy(trained / "demos.npz", tmp_path / "good.npz")
    write(tmp_path / "bad.npz")
    proc = cli(["train", str(trained / "learn.yaml"), "--demos", "bad.npz", "--epochs", "1",
                "-o", "t"], tmp_path)
    if message is None:  # a well-formed if oddly named demonstration trains
        assert proc.returncode == 0, proc.stderr[-2000:]
        return
    assert_refused(proc, message)


def test_unwritable_cache_is_one_message_and_the_slow_path(tmp_path):
    (tmp_path / "afile").write_text("")
    proc = api(f"p = treespec.load({str(ROOT / 'examples' / 'planar_reach.yaml')!r}).compile()"
               "\nassert p.backend == 'casadi'\nprint(p(np.zeros(3)))", tmp_path,
               {"TREESPEC_CACHE": str(tmp_path / "afile" / "cache")})
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "is not writable" in proc.stderr and "TREESPEC_CACHE" in proc.stderr


def test_recursion_limit_cases_run_in_the_limits(tmp_path):
    """The runner itself: a case that allocates past the memory limit fails, not the suite."""
    import sys

    proc = run_limited([sys.executable, "-c", "x = bytearray(8 << 30)"], tmp_path)
    assert proc.returncode != 0 and "MemoryError" in proc.stderr
