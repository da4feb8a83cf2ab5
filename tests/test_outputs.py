"""Outputs never destroy inputs: a folder treespec writes is new, empty, or one it wrote
before (--force), written whole or not at all, never holding an input nor lying inside an
input folder; Ctrl-C exits 130 and leaves nothing half-written."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import LEARN
from hostile import assert_refused, cli

import treespec
from treespec.files import MARK, OutputError, OutputFolder, check_output_folder


@pytest.fixture
def learn(tmp_path):
    (tmp_path / "learn.yaml").write_text(LEARN)
    (tmp_path / "demos").mkdir()
    t = np.linspace(0, 2, 40)
    q = np.stack([np.exp(-t) * 0.5, np.exp(-t) * 0.2], 1)
    np.savetxt(tmp_path / "demos" / "d0.csv", np.column_stack([t, q]), delimiter=",",
               header="t,q0,q1", comments="")
    return tmp_path


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


@pytest.mark.parametrize("target", ["casadi", "c"])
def test_compile_refuses_a_folder_of_the_users(planar, target):
    out = planar / "mine"
    out.mkdir()
    (out / "Makefile").write_text("all:\n\techo mine\n")
    (out / "spec.yaml").write_text("my notes\n")
    before = _tree(out)
    proc = cli(["compile", "../spec.yaml", "--target", target, "-o", "."], out)
    assert_refused(proc, "not empty and was not written by treespec")
    proc = cli(["compile", "spec.yaml", "--target", target, "-o", "mine", "--force"], planar)
    assert_refused(proc, "was not written by treespec")  # --force replaces only treespec's
    assert _tree(out) == before


@pytest.mark.parametrize("target", ["casadi", "c"])
def test_compile_never_writes_into_the_folder_of_its_inputs(planar, target):
    before = _tree(planar)
    proc = cli(["compile", "spec.yaml", "--target", target, "-o", "."], planar)
    assert_refused(proc, "holds an input of this command")
    assert _tree(planar) == before


def test_a_second_compile_needs_force_and_replaces_the_whole_folder(planar):
    assert cli(["compile", "spec.yaml", "--target", "c", "-o", "out"], planar).returncode == 0
    first = _tree(planar / "out")
    assert MARK in first and "Makefile" in first
    assert_refused(cli(["compile", "spec.yaml", "-o", "out"], planar), "pass --force")
    assert _tree(planar / "out") == first
    proc = cli(["compile", "spec.yaml", "-o", "out", "--force"], planar)
    assert proc.returncode == 0, proc.stderr
    second = _tree(planar / "out")
    assert "Makefile" not in second and "manifest.json" in second  # replaced, not mixed
    assert treespec.load_policy(planar / "out")(np.zeros(3)).shape == (3,)
    (planar / "out" / "notes.txt").write_text("mine")  # a user's file in treespec's folder
    proc = cli(["compile", "spec.yaml", "-o", "out", "--force"], planar)
    assert_refused(proc, "notes.txt, which treespec compile did not write there")
    assert (planar / "out" / "notes.txt").read_text() == "mine"
    leftovers = [p.name for p in planar.iterdir() if ".partial-" in p.name or ".old-" in p.name]
    assert leftovers == []


def test_spheres_never_replaces_the_urdf_it_reads(planar):
    before = (planar / "planar3.urdf").read_bytes()
    proc = cli(["spheres", "planar3.urdf", "-o", "planar3.urdf"], planar)
    assert_refused(proc, "is an input of this command")
    assert (planar / "planar3.urdf").read_bytes() == before


def test_single_file_outputs_refuse_inputs_and_unknown_suffixes(planar):
    shutil.copy(planar / "spec.yaml", planar / "s.png")  # a spec whose name is a figure's
    before = _tree(planar)
    assert_refused(cli(["graph", "s.png", "-o", "s.png"], planar), "is an input of this command")
    assert_refused(cli(["graph", "spec.yaml", "-o", "x.txt"], planar),
                   "end the file name with one of them")
    assert_refused(cli(["view", "spec.yaml", "--q", "0,0,0", "-o", "x.txt"], planar),
                   "figures are written")
    assert _tree(planar) == before


def test_train_refuses_the_demonstrations_folder_and_earlier_weights(learn):
    before = _tree(learn / "demos")
    proc = cli(["train", "learn.yaml", "--demos", "demos", "-o", "demos"], learn)
    assert_refused(proc, "holds an input of this command")
    proc = cli(["train", "learn.yaml", "--demos", "demos", "-o", "demos/run"], learn)
    assert_refused(proc, "lies inside the input folder")
    assert _tree(learn / "demos") == before
    proc = cli(["train", "learn.yaml", "--demos", "demos", "-o", "run"], learn)
    assert proc.returncode == 0, proc.stderr[-2000:]
    weights = (learn / "run" / "weights.safetensors").read_bytes()
    proc = cli(["train", "learn.yaml", "--demos", "demos", "-o", "run", "--seed", "3"], learn)
    assert_refused(proc, "pass --force")
    assert (learn / "run" / "weights.safetensors").read_bytes() == weights
    proc = cli(["train", "learn.yaml", "--demos", "demos", "-o", "run", "--seed", "3",
                "--force"], learn)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (learn / "run" / "weights.safetensors").read_bytes() != weights


def test_rollout_refuses_a_folder_that_holds_its_starts(planar):
    np.save(planar / "starts.npy", np.zeros((2, 3)))
    proc = cli(["rollout", "spec.yaml", "--q0", "starts.npy", "--duration", "0.1", "-o", "."],
               planar)
    assert_refused(proc, "holds an input of this command")
    proc = cli(["rollout", "spec.yaml", "--q0", "starts.npy", "--duration", "0.1", "-o", "r"],
               planar)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert {"rollout.npz", MARK} <= set(_tree(planar / "r"))


def test_the_api_follows_the_same_rules(planar):
    policy = treespec.load(planar / "spec.yaml").compile(native=False)
    (planar / "taken").mkdir()
    (planar / "taken" / "keep.txt").write_text("mine")
    with pytest.raises(OutputError, match="not written by treespec"):
        policy.save(planar / "taken")
    with pytest.raises(OutputError, match="holds an input"):
        policy.export_c(planar, build=False)
    policy.save(planar / "p")
    with pytest.raises(OutputError, match="force=True"):
        policy.save(planar / "p")
    policy.save(planar / "p", force=True)
    (planar / "file").write_text("x")
    with pytest.raises(OutputError, match="not a folder"):
        check_output_folder(planar / "file", "test")
    assert (planar / "taken" / "keep.txt").read_text() == "mine"


def test_an_exception_inside_an_output_folder_leaves_nothing(tmp_path):
    with pytest.raises(KeyboardInterrupt), OutputFolder(tmp_path / "o", "test") as staged:
        (staged / "half").write_text("x")
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_during_compile_exits_130_and_leaves_nothing(planar):
    """A real SIGINT, sent once the export's staging folder exists (the test build runs)."""
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    proc = subprocess.Popen([sys.executable, "-m", "treespec.cli", "compile", "spec.yaml",
                             "--target", "c", "-o", "out"], cwd=planar, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if any(".out.partial-" in p.name for p in planar.iterdir()):
            break
        time.sleep(0.005)
    assert proc.poll() is None, "the compile ended before it could be interrupted"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    assert sorted(p.name for p in planar.iterdir()) == ["planar3.urdf", "spec.yaml"]
