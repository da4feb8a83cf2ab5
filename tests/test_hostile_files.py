"""Files that are not what they claim, URDF structure, YAML types and saved-policy folders.

Every case runs in a child process with a time and memory limit (tests/hostile.py): a
FIFO that blocked would be a failed case, not a stuck suite. Each must end in exit
status 2 with a message that names the file and the problem.
"""

from __future__ import annotations

import json
import os
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hostile import api, assert_refused, cli

ROOT = Path(__file__).resolve().parents[1]
HEAD = "treespec: 1\nname: h\n"
REG = "leaves:\n  r: {node: root, type: regularizer}\n"
POINT = HEAD + "robot: {dof: 2}\n"
LEARN = POINT + ("leaves:\n  f: {node: root, type: learned, goal: [0.0, 0.0], layers: 2, "
                 "features: 8, hidden: [8]}\n  limits: {node: root, type: posture}\n"
                 "train: {epochs: 1, batch_size: 16}\n")


def joint(name, parent, child, axis="0 0 1", extra=""):
    return (f"<joint name='{name}' type='revolute'><parent link='{parent}'/>"
            f"<child link='{child}'/><axis xyz='{axis}'/>"
            f"<limit lower='-1' upper='1' effort='1' velocity='1'/>{extra}</joint>")


def robot(*parts, links=("base", "a", "b"), head="<robot name='u'>"):
    return head + "".join(f"<link name='{n}'/>" for n in links) + "".join(parts) + "</robot>"


GOOD = robot(joint("j1", "base", "a"), joint("j2", "a", "b", "0 1 0"))


# --- files that are not regular files, or are too large --------------------------------

def _fifo(path: Path) -> None:
    os.mkfifo(path)


def _sparse(path: Path, size: int) -> None:
    with open(path, "wb") as fh:
        fh.truncate(size)


@pytest.fixture
def learn(tmp_path):
    (tmp_path / "learn.yaml").write_text(LEARN)
    t = np.linspace(0, 2, 40)
    from treespec.learn.demos import save_demos_npz
    save_demos_npz(tmp_path / "good.npz", ["q0", "q1"],
                   [(t, np.stack([np.exp(-t) * 0.5, np.exp(-t) * 0.2], 1))])
    return tmp_path


FILE_ROLES = {  # role: (argv with {f} for the hostile file, its suffix, words in the message)
    "spec": (["validate", "{f}"], ".yaml", "spec"),
    "urdf": (["validate", "s.yaml"], ".urdf", "URDF"),
    "demos_npz": (["train", "learn.yaml", "--demos", "{f}", "-o", "t"], ".npz",
                  "demonstrations"),
    "demos_csv": (["train", "learn.yaml", "--demos", "{f}", "-o", "t"], ".csv",
                  "demonstrations"),
    "weights": (["compile", "learn.yaml", "--weights", "{f}", "-o", "c"], ".safetensors",
                "weights"),
    "starts": (["rollout", "s2.yaml", "--q0", "{f}", "-o", "r"], ".csv", "starts"),
}


@pytest.mark.parametrize("role", sorted(FILE_ROLES))
@pytest.mark.parametrize("kind", ["fifo", "folder", "sparse"])
def test_a_file_that_is_not_a_bounded_regular_file_is_refused(role, kind, learn):
    args, suffix, what = FILE_ROLES[role]
    f = learn / f"hostile{suffix}"
    if kind == "fifo":
        _fifo(f)
    elif kind == "folder":
        f.mkdir()
    else:
        _sparse(f, 40 << 30)  # 40 GiB of holes: costs nothing unless it is read
    (learn / "s.yaml").write_text(HEAD + f"robot: {{urdf: {f.name}}}\n" + REG)
    (learn / "s2.yaml").write_text(POINT + REG)
    proc = cli([a.format(f=f.name) for a in args], learn)
    expected = {"fifo": "a FIFO (named pipe)", "folder": "a folder",
                "sparse": f"{40 << 30} bytes; treespec reads {what} files up to"}[kind]
    if kind == "folder" and role in ("demos_npz", "demos_csv"):
        expected = "folder"  # a folder of demonstrations is read as one, and this one is empty
    elif kind == "folder" and role in ("spec", "weights"):
        expected = "is a directory"  # the command line's own check
    assert_refused(proc, expected)


def test_a_fifo_as_a_saved_policy_file_is_refused(tmp_path):
    import treespec

    folder = tmp_path / "p"
    treespec.load(ROOT / "examples" / "planar_reach.yaml").compile().save(folder)
    (folder / "manifest.json").unlink()
    _fifo(folder / "manifest.json")
    assert_refused(api(f"treespec.load_policy({str(folder)!r})", tmp_path),
                   "a FIFO (named pipe)")


# --- includes -------------------------------------------------------------------------

BODIES = "bodies:\n  b: {link: root, spheres: [[0, 0, 0, 0.1]]}\n"


@pytest.mark.parametrize("where", ["parent", "absolute", "link_out", "nul"])
def test_an_include_outside_the_spec_folder_is_refused(where, tmp_path):
    spec_dir = tmp_path / "spec"
    spec_dir.mkdir()
    secret = tmp_path / "secret.yaml"
    secret.write_text("first line of a file the spec may not read\n")
    name = {"parent": "../secret.yaml", "absolute": str(secret), "link_out": "inside.yaml",
            "nul": "a\\0b.yaml"}[where]
    if where == "link_out":
        (spec_dir / "inside.yaml").symlink_to(secret)
    (spec_dir / "s.yaml").write_text(POINT + f'include: ["{name}"]\n' + REG)
    proc = cli(["validate", "s.yaml"], spec_dir)
    assert_refused(proc, "outside the spec's folder" if where != "nul" else "include[0]")
    assert "first line" not in proc.stderr


def test_an_include_below_the_spec_folder_is_read(tmp_path):
    (tmp_path / "bodies").mkdir()
    (tmp_path / "bodies" / "b.yaml").write_text(BODIES.replace("root", "j"))
    (tmp_path / "s.yaml").write_text(POINT + "include: [bodies/b.yaml]\n" + REG)
    proc = cli(["validate", "s.yaml"], tmp_path)
    # the include is read (its body names a link the point robot lacks: a located error in it)
    assert "b.yaml" in proc.stderr and "outside" not in proc.stderr, proc.stderr


def test_the_tasks_include_the_same_bodies_as_the_examples():
    assert (ROOT / "tasks" / "bodies" / "panda.yaml").read_text() == \
        (ROOT / "examples" / "bodies" / "panda.yaml").read_text()


# --- YAML scalar types ----------------------------------------------------------------

@pytest.mark.parametrize(("value", "message"), [
    ("!!binary aGVsbG8=", "the YAML type 'tag:yaml.org,2002:binary' is not used"),
    ('!!int "zz"', "'zz' is not a valid !!int"),
    ('!!float "x"', "'x' is not a valid !!float"),
    ("!!set {a, b}", "valid integer"),
    ("!custom 3", "the YAML type '!custom' is not used"),
])
def test_yaml_values_of_other_types_are_refused_where_they_stand(value, message, tmp_path):
    (tmp_path / "s.yaml").write_text(HEAD + f"robot: {{dof: {value}}}\n" + REG)
    proc = cli(["validate", "s.yaml"], tmp_path)
    assert_refused(proc, message)
    assert "s.yaml:3:" in proc.stderr, proc.stderr


def test_a_date_in_an_included_file_is_its_text(tmp_path):
    (tmp_path / "b.yaml").write_text("bodies:\n  x: {link: 2024-01-01, spheres: "
                                     "[{offset: [0, 0, 0], radius: 0.1}]}\n")
    (tmp_path / "s.yaml").write_text(POINT + "include: [b.yaml]\n" + REG)
    proc = cli(["validate", "s.yaml"], tmp_path)
    assert_refused(proc, "b.yaml:2:")
    assert "2024-01-01" in proc.stderr  # the link name as written, not a date object


def test_a_name_too_long_for_file_names_is_refused(tmp_path):
    (tmp_path / "s.yaml").write_text(POINT + f"leaves:\n  {'a' * 300}: {{node: root, "
                                     "type: regularizer}\n")
    assert_refused(cli(["validate", "s.yaml"], tmp_path), "at most 64 characters")


# --- URDF structure -------------------------------------------------------------------

URDFS = {  # name: (URDF text, words in the message)
    "two_parents": (robot(joint("j1", "base", "a"), joint("j2", "a", "b"),
                          joint("j3", "base", "b")), "link 'b' has two parents"),
    "loop": (robot(joint("j1", "a", "b"), joint("j2", "b", "a"), links=("base", "a", "b"),
                   head="<robot name='u'>"), "closes a loop"),
    "two_roots": (robot(joint("j1", "base", "a"), links=("base", "a", "c")),
                  "2 root links (base, c)"),
    "unknown_child": (robot(joint("j1", "base", "nowhere")), "naming a link"),
    "two_children": (robot("<joint name='j1' type='revolute'><parent link='base'/>"
                           "<child link='a'/><child link='b'/><axis xyz='0 0 1'/></joint>"),
                     "one <child link=...>"),
    "duplicate_link": (robot(joint("j1", "base", "a"), links=("base", "a", "a")),
                       "link 'a' is defined twice"),
    "namespace": (robot(joint("j1", "base", "a"), joint("j2", "a", "b"),
                        head="<robot name='u' xmlns='http://example.com/urdf'>"),
                  "may not be in an XML namespace"),
    "doctype": ("<?xml version='1.0'?><!DOCTYPE robot [<!ENTITY n 'j1'>]>" + robot(
        joint("&n;", "base", "a"), joint("j2", "a", "b")), "document type declaration"),
    "control_char": (robot(joint("j&#9;x", "base", "a"), joint("j2", "a", "b")),
                     "control character"),
    "axis_nan": (robot(joint("j1", "base", "a", "0 0 nan"), joint("j2", "a", "b")),
                 "is not three numbers"),
    "axis_two": (robot(joint("j1", "base", "a", "0 1"), joint("j2", "a", "b")),
                 "is not three numbers"),
    "mimic_elsewhere": (robot(joint("j1", "base", "a"), joint(
        "j2", "a", "b", extra="<mimic joint='other/j1'/>")), "other/j1"),
    "root_element": ("<model name='u'><link name='a'/></model>", "not <robot>"),
}


@pytest.mark.parametrize("case", sorted(URDFS))
def test_a_urdf_the_format_does_not_allow_is_refused(case, tmp_path):
    text, message = URDFS[case]
    (tmp_path / "u.urdf").write_text(text)
    (tmp_path / "s.yaml").write_text(HEAD + "robot: {urdf: u.urdf}\n" + REG)
    proc = cli(["validate", "s.yaml"], tmp_path)
    assert_refused(proc, message)
    assert "robot.urdf" in proc.stderr


def test_a_short_or_long_axis_is_normalised_as_the_format_says(tmp_path):
    import treespec

    q = np.array([0.3, -0.4])
    out = []
    for i, axis in enumerate(["0 0 1", "0 0 1e-12", "0 0 250"]):
        d = tmp_path / str(i)
        d.mkdir()
        (d / "u.urdf").write_text(robot(joint("j1", "base", "a", axis),
                                        joint("j2", "a", "b", "0 1 0")))
        (d / "s.yaml").write_text(HEAD + "robot: {urdf: u.urdf}\nnodes:\n  p: {parent: root, "
                                  "map: {type: frame_point, frame: b, offset: [0.1, 0.2, 0.3]}}"
                                  "\nleaves:\n  a: {node: p, type: attractor, goal: [0.1, 0.1,"
                                  " 0.2]}\n  r: {node: root, type: regularizer}\n")
        out.append(treespec.load(d / "s.yaml").compile()(q))
    assert np.allclose(out[1], out[0], rtol=0, atol=1e-12), out
    assert np.allclose(out[2], out[0], rtol=0, atol=1e-12), out


# --- demonstrations -------------------------------------------------------------------

def _huge_header(path: Path) -> None:
    """An .npz whose one member's header claims 10^12 float64s in a few bytes."""
    header = "{'descr': '<f8', 'fortran_order': False, 'shape': (1000000, 1000000), }"
    header = header.ljust(118) + "\n"
    member = b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header.encode()
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("joint_names.npy", _npy(np.array(["q0", "q1"])))
        zf.writestr("demo0_t.npy", _npy(np.arange(3.0)))
        zf.writestr("demo0_q.npy", member + b"\0" * 64)


def _npy(a: np.ndarray) -> bytes:
    import io
    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


def _bomb(path: Path) -> None:
    """A zip whose member inflates to 1 GiB of zeros (a few MB on disk)."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        with zf.open("demo0_q.npy", "w", force_zip64=True) as fh:
            block = b"\0" * (1 << 20)
            for _ in range(1024):
                fh.write(block)


DEMO_TYPES = {
    "complex": (lambda: np.zeros((3, 2), complex), "dtype complex128 is not a real number"),
    "datetime": (lambda: np.zeros((3, 2), "datetime64[s]"), "dtype datetime64[s] is not a real"),
    "timedelta": (lambda: np.zeros((3, 2), "timedelta64[s]"), "timedelta64[s] is not a real"),
    "bool": (lambda: np.zeros((3, 2), bool), "dtype bool is not a real number"),
}


@pytest.mark.parametrize("case", sorted(DEMO_TYPES))
def test_demonstrations_that_are_not_real_numbers_are_refused(case, learn):
    make, message = DEMO_TYPES[case]
    np.savez(learn / "bad.npz", joint_names=np.array(["q0", "q1"]), demo0_t=np.arange(3.0),
             demo0_q=make())
    proc = cli(["train", "learn.yaml", "--demos", "bad.npz", "-o", "t"], learn)
    assert_refused(proc, message)


@pytest.mark.parametrize(("write", "message"), [
    (_huge_header, "claims shape (1000000, 1000000)"),
    (_bomb, "the archive declares 1073741824 bytes of arrays"),
])
def test_an_npz_that_claims_more_than_it_holds_is_refused_before_allocating(write, message,
                                                                            learn):
    write(learn / "bad.npz")
    proc = cli(["train", "learn.yaml", "--demos", "bad.npz", "-o", "t"], learn)
    assert_refused(proc, message)


def test_a_ragged_csv_row_names_its_line(learn):
    (learn / "bad.csv").write_text("t,q0,q1\n0,0,0\n0.1,0.1\n")
    proc = cli(["train", "learn.yaml", "--demos", "bad.csv", "-o", "t"], learn)
    assert_refused(proc, "bad.csv:3")


def test_no_demonstrations_found_lists_the_keys_it_looked_for(learn):
    np.savez(learn / "bad.npz", joint_names=np.array(["q0", "q1"]), x=np.zeros(3))
    proc = cli(["train", "learn.yaml", "--demos", "bad.npz", "-o", "t"], learn)
    assert_refused(proc, "'demo<i>_t', 'demo<i>_q'")


# --- starts and rollouts --------------------------------------------------------------

def test_a_rollout_larger_than_the_bound_is_refused_before_allocating(tmp_path):
    (tmp_path / "s.yaml").write_text(POINT + REG)
    np.save(tmp_path / "starts.npy", np.zeros((90_000, 2)))
    proc = cli(["rollout", "s.yaml", "--q0", "starts.npy", "--duration", "100", "--dt",
                "0.01", "-o", "r"], tmp_path)
    assert_refused(proc, "bytes of trajectories; treespec holds up to")


def test_starts_that_are_not_real_numbers_are_refused(tmp_path):
    (tmp_path / "s.yaml").write_text(POINT + REG)
    np.save(tmp_path / "starts.npy", np.zeros((2, 2), complex))
    assert_refused(cli(["rollout", "s.yaml", "--q0", "starts.npy", "-o", "r"], tmp_path),
                   "starts must be real numbers, found dtype complex128")


# --- saved policies -------------------------------------------------------------------

def _resave_manifest(folder: Path, change) -> None:
    """Edit the manifest as a forger would: the checksums stay consistent."""
    import hashlib

    m = json.loads((folder / "manifest.json").read_text())
    change(m, folder)
    m["files"] = {n: hashlib.sha256((folder / n).read_bytes()).hexdigest() for n in m["files"]}
    (folder / "manifest.json").write_text(json.dumps(m))


@pytest.fixture(scope="module")
def saved_learned(tmp_path_factory):
    import treespec

    d = tmp_path_factory.mktemp("saved_learned")
    (d / "learn.yaml").write_text(LEARN)
    treespec.load(d / "learn.yaml").compile().save(d / "policy")
    return d / "policy"


def test_a_saved_policy_without_its_weights_is_refused(saved_learned, tmp_path):
    folder = tmp_path / "p"
    shutil.copytree(saved_learned, folder)
    _resave_manifest(folder, lambda m, d: m["files"].pop("weights.safetensors"))
    assert_refused(api(f"treespec.load_policy({str(folder)!r})", tmp_path),
                   "lists no weights.safetensors")


def test_a_saved_spec_that_includes_a_file_is_refused(saved_learned, tmp_path):
    folder = tmp_path / "p"
    shutil.copytree(saved_learned, folder)
    (tmp_path / "outside.yaml").write_text(BODIES)

    def include(m, d):
        text = (d / "spec.yaml").read_text()
        data = json.loads(text) if text.lstrip().startswith("{") else None
        if data is None:
            text = text + "include: [../outside.yaml]\n"
        else:
            data["include"] = ["../outside.yaml"]
            text = json.dumps(data)
        (d / "spec.yaml").write_text(text)

    _resave_manifest(folder, include)
    assert_refused(api(f"treespec.load_policy({str(folder)!r})", tmp_path),
                   "a saved spec includes no other files")


@pytest.mark.parametrize("where", ["manifest", "weights_meta"])
def test_deeply_nested_json_is_one_message(where, saved_learned, tmp_path):
    folder = tmp_path / "p"
    shutil.copytree(saved_learned, folder)
    deep = "[" * 100_000 + "]" * 100_000
    if where == "manifest":
        (folder / "manifest.json").write_text('{"format": 2, "x": ' + deep + "}")
        needle = "not a saved treespec policy"
    else:
        from safetensors import safe_open
        from safetensors.numpy import load_file, save_file

        path = folder / "weights.safetensors"
        with safe_open(str(path), framework="numpy") as f:
            meta = dict(f.metadata())
        meta["leaves"] = deep
        save_file(load_file(str(path)), str(path), metadata=meta)
        _resave_manifest(folder, lambda m, d: None)
        needle = "metadata 'leaves' is not JSON"
    assert_refused(api(f"treespec.load_policy({str(folder)!r})", tmp_path), needle)
