"""The run-directory lock: a second run into a directory is refused while the first lives; a
lock left by a killed run blocks nothing."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import pytest
from helpers import CLI_RUN, ENV, assert_one_line, seek_text, wait_for_generation

import warpfish.cli
from warpfish.checkpoint import load_checkpoint
from warpfish.lock import LOCK_NAME, RunLock, RunLockedError


def test_a_held_lock_refuses_a_second_holder_and_is_gone_once_released(tmp_path):
    first = RunLock(tmp_path).acquire()
    assert (tmp_path / LOCK_NAME).read_text().strip() == str(os.getpid())
    with pytest.raises(RunLockedError, match=rf"another warpfish run \(process {os.getpid()}\)"):
        RunLock(tmp_path).acquire()
    first.release()
    assert not (tmp_path / LOCK_NAME).exists()
    with RunLock(tmp_path):  # free again
        assert (tmp_path / LOCK_NAME).exists()
    assert list(tmp_path.iterdir()) == []


def _holder(folder) -> subprocess.Popen:
    code = (f"import sys, time; from warpfish.lock import RunLock; RunLock({str(folder)!r}).acquire(); "
            "print('held', flush=True); time.sleep(600)")  # fmt: skip
    proc = subprocess.Popen([sys.executable, "-c", code], env=ENV, stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "held"
    return proc


def test_a_killed_holders_lock_blocks_nothing(tmp_path):
    proc = _holder(tmp_path)
    with pytest.raises(RunLockedError, match=rf"process {proc.pid}"):
        RunLock(tmp_path).acquire()
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert (tmp_path / LOCK_NAME).read_text().strip() == str(proc.pid)  # the stale file stays...
    with RunLock(tmp_path):  # ...and does not block
        assert (tmp_path / LOCK_NAME).read_text().strip() == str(os.getpid())


def test_two_evolutions_into_one_directory(tmp_path, capsys, monkeypatch):
    """The second `evolve` into a running run's --out is refused (exit 2, naming the first's
    process), leaving the first's files alone; after the first is SIGKILLed, --resume runs."""
    (tmp_path / "seek.toml").write_text(seek_text(CLI_RUN, generations=400, seed=3))
    (tmp_path / "other.toml").write_text(seek_text(CLI_RUN, generations=400, seed=4))
    cmd = [sys.executable, "-m", "warpfish", "evolve", "seek.toml", "--out", "run", "--quiet"]
    first = subprocess.Popen(cmd, cwd=tmp_path, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    ckpt = tmp_path / "run" / "checkpoint.npz"
    wait_for_generation(first, ckpt, 1)
    monkeypatch.chdir(tmp_path)
    for scene, extra in (("other.toml", []), ("seek.toml", ["--resume"])):
        rc = warpfish.cli.main(["evolve", scene, "--out", "run", "--quiet", *extra])
        assert rc == 2
        assert_one_line(capsys.readouterr().err, f"run: another warpfish run (process {first.pid})")
    assert json.loads((tmp_path / "run" / "scene.json").read_text())["evolution"]["seed"] == 3
    first.send_signal(signal.SIGKILL)
    first.wait()
    done = load_checkpoint(ckpt)["generation"]
    resume = ["evolve", "seek.toml", "--out", "run", "--quiet", "--resume", "--generations", str(done + 1)]
    rc = warpfish.cli.main(resume)
    assert rc == 0, capsys.readouterr().err
    assert load_checkpoint(ckpt)["generation"] == done + 1
    assert not (tmp_path / "run" / LOCK_NAME).exists()


def test_the_run_directory_locks_and_takes_back_what_a_failed_fresh_run_wrote(tmp_path):
    """``RunDirectory``: made and locked while held; a fresh run that fails before its first
    checkpoint leaves nothing (not even the folders it made); once a checkpoint is there, a
    failure keeps every file."""
    from warpfish.evolve import RunDirectory, RunState
    from warpfish.strategies import from_section

    scene = warpfish.load_scene("light_seek.toml")
    out = tmp_path / "new" / "run"
    with pytest.raises(KeyboardInterrupt):
        with RunDirectory(out, fresh=True) as run:
            run.write_scene(scene)
            run.write_log([])
            assert (out / LOCK_NAME).exists() and (out / "scene.json").exists()
            with pytest.raises(RunLockedError):
                RunDirectory(out, fresh=True).__enter__()
            raise KeyboardInterrupt
    assert not (tmp_path / "new").exists()
    with pytest.raises(KeyboardInterrupt):
        with RunDirectory(out, fresh=True) as run:
            run.write_scene(scene)
            state = RunState(from_section(scene.evolution, 29))
            genomes = state.strategy.ask()
            state.strategy.tell(-(genomes**2).sum(axis=1))  # one generation
            state.rows.append({"generation": 0})
            state.history.append(genomes[0])
            run.write_checkpoint(state, scene)
            raise KeyboardInterrupt
    assert sorted(p.name for p in out.iterdir()) == ["checkpoint.npz", "scene.json"]
    assert json.loads((out / "scene.json").read_text()) == scene.to_dict()
    assert load_checkpoint(out / "checkpoint.npz")["scene"] == scene.to_dict()


# -- a run's record is never overwritten or rewritten --------------------------------------------
@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two finished tiny runs of one scene, seeds 0 and 1 (``a``, ``b``)."""
    from warpfish.evolve import evolve

    d = tmp_path_factory.mktemp("runs")
    (d / "seek.toml").write_text(seek_text(CLI_RUN))
    for name, seed in (("a", 0), ("b", 1)):
        evolve(warpfish.load_scene(d / "seek.toml"), d / name, seed=seed, progress=False, movie=False)
    return d


def _copy(runs, tmp_path, name="a"):
    import shutil

    shutil.copy(runs / "seek.toml", tmp_path / "seek.toml")
    shutil.copytree(runs / name, tmp_path / "run")
    return tmp_path / "run"


def _files(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.mark.parametrize(
    "extra, remove, words",
    [
        ([], "checkpoint.npz", ["run: holds a finished run (best.npz, log.csv, fitness.png, champion.png)",
                                "a fresh run would overwrite"]),
        ([], "best.npz", ["run/checkpoint.npz: a run is already there; pass --resume"]),
        (["--resume", "--generations", "1"], None, ["--generations 1: the run in run has done 2 generations",
                                                     "resume with --generations 2 or more"]),
        (["--resume"], None, ["run: the run is complete (2 generations", "nothing to resume"]),
    ],
)  # fmt: skip
def test_a_run_is_never_overwritten_or_shortened(runs, tmp_path, capsys, monkeypatch, extra, remove, words):
    """A fresh run into a finished run's directory (its best.npz and log.csv, no checkpoint), a
    resume to fewer generations than are done, a resume of a complete run: refused, every file
    as it was."""
    run = _copy(runs, tmp_path)
    if remove:
        (run / remove).unlink()
    before = _files(run)
    monkeypatch.chdir(tmp_path)
    rc = warpfish.cli.main(["evolve", "seek.toml", "--out", "run", "--quiet", *extra])
    assert rc == 2
    assert_one_line(capsys.readouterr().err, *words)
    assert _files(run) == before


def test_a_checkpoint_from_another_run_is_refused(runs, tmp_path, capsys, monkeypatch):
    """Run b's checkpoint copied into run a: its scene is not a's scene.json; with b's scene.json
    copied too, its log is not a's log.csv. Refused both times, a's record untouched."""
    run = _copy(runs, tmp_path)
    (run / "checkpoint.npz").write_bytes((runs / "b" / "checkpoint.npz").read_bytes())
    monkeypatch.chdir(tmp_path)
    args = ["evolve", "seek.toml", "--out", "run", "--quiet", "--seed", "1", "--resume", "--generations", "3"]
    before = _files(run)
    assert warpfish.cli.main(args) == 2
    assert_one_line(capsys.readouterr().err, "run/checkpoint.npz: not this run's checkpoint",
                    "[evolution] seed 0 in scene.json, 1 in the checkpoint")  # fmt: skip
    assert _files(run) == before
    (run / "scene.json").write_bytes((runs / "b" / "scene.json").read_bytes())
    before = _files(run)
    assert warpfish.cli.main(args) == 2
    assert_one_line(capsys.readouterr().err, "run/checkpoint.npz: not this run's checkpoint", "generation 0 has best",
                    "run/log.csv")  # fmt: skip
    assert _files(run) == before


def test_a_write_that_fails_mid_run_names_the_file_and_what_is_saved(tmp_path, capsys, monkeypatch):
    """The run directory turning unwritable after generation 1 (the checkpoint's rename refused,
    as on a read-only folder): one line names checkpoint.npz and the generation its previous
    version holds, with the resume command; the lock file that cannot be removed is no error."""
    import errno
    from pathlib import Path

    import warpfish.outputs as outputs

    real_replace, real_unlink = os.replace, Path.unlink
    writes = []

    def replace(src, dst):
        if str(dst).endswith("checkpoint.npz"):
            writes.append(dst)
            if len(writes) == 2:
                raise PermissionError(errno.EACCES, "Permission denied", str(src))
        return real_replace(src, dst)

    def unlink(self, missing_ok=False):
        if self.name == LOCK_NAME:
            raise PermissionError(errno.EACCES, "Permission denied", str(self))
        return real_unlink(self, missing_ok=missing_ok)

    monkeypatch.setattr(outputs.os, "replace", replace)
    monkeypatch.setattr(Path, "unlink", unlink)
    (tmp_path / "seek.toml").write_text(seek_text(CLI_RUN))
    monkeypatch.chdir(tmp_path)
    rc = warpfish.cli.main(["evolve", "seek.toml", "--out", "run", "--quiet"])
    assert rc == 2
    line = assert_one_line(capsys.readouterr().err, "run/checkpoint.npz: cannot write it (Permission denied)",
                           "holds generation 1 of 2")  # fmt: skip
    assert line.endswith("continue with: warpfish evolve seek.toml --out run --resume --generations 2")
    assert load_checkpoint(tmp_path / "run" / "checkpoint.npz")["generation"] == 1
    assert not [p for p in (tmp_path / "run").iterdir() if ".tmp" in p.name]  # no temporary file left
