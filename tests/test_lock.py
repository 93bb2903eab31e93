"""The run-directory lock: a second run into a directory is refused while the first lives; a
lock left by a killed run blocks nothing."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import pytest
from helpers import wait_for_generation
from test_cli_errors import ENV, assert_one_line, seek_text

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
    (tmp_path / "seek.toml").write_text(seek_text(generations=400, seed=3))
    (tmp_path / "other.toml").write_text(seek_text(generations=400, seed=4))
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
