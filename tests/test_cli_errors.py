"""Every subcommand with bad values: exit status 2 (1 for an unstable run, 130 for Ctrl-C), one
``warpfish: ...`` line on stderr naming the flag or the key, no traceback, nothing left behind."""

from __future__ import annotations

import importlib
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import warp as wp
from helpers import CLI_RUN, ENV, ROOT, assert_one_line, listing, run_cli, seek_text, wait_for_generation

import warpfish
import warpfish.cli
from warpfish.evolve import evolve


def paper_text() -> str:
    return warpfish.scene.default_scene_path().read_text()


@pytest.fixture(scope="module")
def place(tmp_path_factory):
    """A folder with the inputs the bad commands need: scenes, a 5-fish trajectory, a finished
    tiny run, a plain file where a directory would be expected."""
    d = tmp_path_factory.mktemp("inputs")
    (d / "seek.toml").write_text(seek_text(CLI_RUN))
    paper = paper_text()
    (d / "dt.toml").write_text(paper.replace("dt = 0.0005", "dt = 0.1"))
    (d / "seek_dt.toml").write_text(seek_text(CLI_RUN).replace("dt = 0.001", "dt = 0.1"))
    (d / "stiff.toml").write_text(paper.replace("stiffness = 100.0", "stiffness = 1e12"))
    (d / "passes.toml").write_text(paper.replace("iterations = 1", "iterations = 1000000000"))
    nine = "plate_widths = [0.060, 0.090, 0.050, 0.030, 0.020, 0.020, 0.020, 0.020, 0.050]"
    (d / "nine.toml").write_text(paper.replace("plate_widths = [0.060, 0.090, 0.050, 0.030, 0.020, 0.050]", nine))
    (d / "a_file").write_text("not a directory")
    seek = seek_text(CLI_RUN)
    hostile = {  # scenes refused before the work (more in tests/test_scene_limits.py)
        "far.toml": paper.replace("position = [0.0, 0.0, -1.0]", "position = [1e12, 0.0, -1.0]"),
        "dense.toml": paper.replace("plate_density = 1000.0", "plate_density = 1e308"),
        "mirror_odd.toml": seek_text(CLI_RUN, trials=3),
        "backwards.toml": seek.replace("distance = [0.4, 0.7]", "distance = [0.7, 0.4]"),
        "at_the_eye.toml": seek.replace("distance = [0.4, 0.7]", "distance = [1e-9, 1e-9]"),
        "long_episode.toml": seek_text(CLI_RUN, episode_seconds=1e9),
        "numb.toml": seek.replace("amplitude = 0.2", "amplitude = 0.0"),
        "limp.toml": seek.replace("stiffness = 100.0", "stiffness = 0.0"),
        "held_out.toml": seek.replace("held_out = 20", "held_out = 10000000"),
        "wide.toml": seek_text(CLI_RUN, strategy="cma_es").replace("hidden = []", "hidden = [100000]"),
        "many_trials.toml": seek_text(CLI_RUN, trials=10_000_000),
    }
    for name, text in hostile.items():
        (d / name).write_text(text)
    (d / "gone.toml").symlink_to("/nonexistent/scene.toml")  # not the installed scene of a name: refused
    scene = warpfish.load_scene("fukumoto2009.toml")
    traj = warpfish.simulate(warpfish.build_model(scene, "cpu"), scene, 0.3, fish_count=5, fps=50.0)
    traj.save(d / "traj.npz")
    evolve(warpfish.load_scene(d / "seek.toml"), d / "run", progress=False)
    (d / "unfinished").mkdir()
    return d


def _can_write(folder: str) -> bool:
    import tempfile

    try:
        with tempfile.TemporaryFile(dir=folder):
            return True
    except OSError:
        return False


CUDA_MISSING = "cuda:99" if wp.get_cuda_device_count() else "cuda"
SYS_WRITABLE = _can_write("/sys")  # /sys refuses new files even to root: the unwritable place

SIMULATE = [
    (["--amplitude", "5"], ["--amplitude 5.0", "[drive] amplitude", "[0, 1)"]),
    (["--amplitude", "-5"], ["--amplitude -5.0", "[drive] amplitude"]),
    (["--seconds", "-1"], ["--seconds -1.0", "> 0"]),
    (["--seconds", "0"], ["--seconds 0.0"]),
    (["--seconds", "nan"], ["--seconds nan"]),
    (["--seconds", "inf"], ["--seconds inf"]),
    (["--seconds", "0.0001"], ["--seconds", "shorter than one substep"]),
    (["--fps", "0"], ["--fps 0.0"]),
    (["--fps", "-10"], ["--fps -10.0"]),
    (["--fps", "1e6"], ["--fps", "faster than the substeps", "2000"]),
    (["--frequency", "1e6"], ["--frequency", "[drive] frequency", "Nyquist", "1000 Hz"]),
    (["--frequency", "nan"], ["--frequency nan", "[drive] frequency", "finite"]),
    (["--phase-lag", "nan"], ["--phase-lag nan", "[drive] phase_lag", "finite"]),
    (["--drive", "triangle"], ["--drive", "invalid choice"]),
    (["--fish", "0"], ["--fish 0", ">= 1"]),
    (["--fish", "x"], ["--fish", "invalid int"]),
    (["--fish", "100000", "--seconds", "1000"], ["needs about", "GB of memory", "--fps", "--fish", "--seconds"]),
    (["--device", "bogus"], ["--device 'bogus'", "not a Warp device"]),
    (["--device", CUDA_MISSING], [f"--device {CUDA_MISSING}", "no such CUDA device"]),
    (["--usd", "fish.txt"], ["--usd fish.txt", ".usd, .usda or .usdc"]),
    (["--usd", "a_file/fish.usdc"], ["--usd a_file/fish.usdc", "is a file"]),
    (["--seconds", "1e5"], ["--seconds 100000.0", "2e+08 substeps", "float32 clock", "8,389 s"]),
    (["--fish", "100000000"], ["--fish 100000000", "5e+07 m from the origin", "[fish] spacing"]),
    (["--out", "loop/o"], ["--out loop/o", "a symlink that loops"]),
    (["--out", "dangling"], ["--out dangling", "a symlink to /nonexistent/warpfish, which does not exist"]),
    (["--usd", "dangling/f.usdc"], ["--usd dangling/f.usdc", "which does not exist"]),
]


@pytest.mark.parametrize("extra, words", SIMULATE, ids=[" ".join(a) for a, _ in SIMULATE])
def test_simulate_refuses_bad_flags(place, tmp_path, capsys, monkeypatch, extra, words):
    work = tmp_path / "work"
    work.mkdir()
    (work / "a_file").write_text("x")
    (work / "loop").symlink_to("loop")
    (work / "dangling").symlink_to("/nonexistent/warpfish")
    before = listing(work)
    rc, out, err = run_cli(["simulate", "fukumoto2009.toml", "--out", "o/deep", *extra], work, capsys, monkeypatch)
    assert rc == 2 and out == ""
    assert_one_line(err, *words)
    assert listing(work) == before  # no partial file, no directory made


SCENES = [
    ("dt.toml", ["dt.toml", "[solver] dt", "0.1 s", "stable only for dt < 4.12 ms"]),
    ("stiff.toml", ["[muscles] stiffness", "1e+12 N/m", "cannot be integrated"]),
    ("passes.toml", ["[solver] iterations", "<= 16"]),
    ("nine.toml", ["[body] plate_widths", "9 plates per side", "at most 8"]),
    ("far.toml", ["far.toml: [fish] position", "1e+12 m from the origin", "beyond 1e+07 m"]),
    ("dense.toml", ["dense.toml: [body] plate_density", "1e+308 is beyond float32's range"]),
    ("gone.toml", ["gone.toml: a symlink to /nonexistent/scene.toml, which does not exist"]),
    ("missing.toml", ["missing.toml", "no such scene file"]),
    (".", ["is a directory, not a scene file"]),
]


@pytest.mark.parametrize("scene, words", SCENES, ids=[s for s, _ in SCENES])
def test_simulate_refuses_scenes_the_solver_cannot_run(place, capsys, monkeypatch, scene, words):
    before = listing(place)
    rc, _, err = run_cli(["simulate", scene, "--out", "new_out"], place, capsys, monkeypatch)
    assert rc == 2
    assert_one_line(err, *words)
    assert listing(place) == before


def test_output_places_are_checked_before_the_work(place, tmp_path, capsys, monkeypatch):
    """--out that is a file, --out below a file, an unwritable --out / --usd: refused at once
    (the scene is not even simulated: a 1000 s run would take minutes)."""
    cases = [
        (["simulate", "fukumoto2009.toml", "--out", "a_file", "--seconds", "1000"], ["--out a_file", "is a file"]),
        (["simulate", "fukumoto2009.toml", "--out", "a_file/o"], ["--out a_file/o", "is a file"]),
        (["evolve", "seek.toml", "--out", "a_file"], ["--out a_file", "is a file"]),
        (["evolve", "seek.toml", "--out", "r", "--usd", "r/champion.txt"], ["--usd r/champion.txt", ".usdc"]),
        (["analyze", "traj.npz", "--out", "a_file"], ["--out a_file", "is a file"]),
        (["export", "traj.npz", "--usd", "a_file/x.usda"], ["--usd a_file/x.usda", "is a file"]),
        (["export", "traj.npz", "--usd", "run"], ["--usd run", ".usd, .usda or .usdc"]),
    ]
    if not SYS_WRITABLE:
        cases += [
            (["simulate", "fukumoto2009.toml", "--out", "/sys/wf"], ["--out /sys/wf", "cannot write"]),
            (["evolve", "seek.toml", "--out", "r", "--usd", "/sys/wf/c.usdc"], ["--usd /sys/wf/c.usdc", "cannot"]),
            (["analyze", "traj.npz", "--out", "/sys/wf"], ["--out /sys/wf", "cannot write"]),
            (["export", "traj.npz", "--usd", "/sys/wf.usdc"], ["--usd /sys/wf.usdc", "cannot write"]),
        ]
    before = listing(place)
    for args, words in cases:
        rc, _, err = run_cli(args, place, capsys, monkeypatch)
        assert rc == 2, args
        assert_one_line(err, *words)
        assert listing(place) == before, args


EVOLVE = [
    (["--population", "1"], ["--population 1", "[evolution] population", ">= 2"]),
    (["--seed", "-1"], ["--seed -1", "[evolution] seed"]),
    (["--generations", "0"], ["--generations 0", "[evolution] generations"]),
    (["--workers", "-2"], ["--workers -2", "[evolution] workers", ">= 0"]),
    (["--device", "bogus"], ["--device 'bogus'"]),
    (["--resume"], ["no checkpoint to resume from"]),
    (["--population", "many"], ["--population", "invalid int"]),
    (["--population", "100000000"], ["--population 100000000", "needs about", "GB of memory", "lower [evolution]"]),
    (["--generations", "1000000000"], ["for 1,000,000,000 generations", "the run's record", "(--generations)"]),
    (["--out", "dangling"], ["--out dangling", "which does not exist"]),
]
if importlib.util.find_spec("ray") is not None:  # without Ray: "--ray needs Ray"
    EVOLVE += [
        (["--ray", "bogus"], ["--ray 'bogus'", "expected auto or HOST:PORT"]),
        (["--ray", "127.0.0.1:1"], ["--ray 127.0.0.1:1", "no Ray cluster answers there"]),
    ]


@pytest.mark.parametrize("extra, words", EVOLVE, ids=[" ".join(a) for a, _ in EVOLVE])
def test_evolve_refuses_bad_flags(place, capsys, monkeypatch, extra, words):
    if not (place / "dangling").is_symlink():
        (place / "dangling").symlink_to("/nonexistent/warpfish")
    before = listing(place)
    rc, out, err = run_cli(["evolve", "seek.toml", "--out", "fresh/run", "--quiet", *extra], place, capsys, monkeypatch)
    assert rc == 2 and out == ""
    assert_one_line(err, *words)
    assert listing(place) == before  # no run directory, no lock, no scene.json


EVOLVE_SCENES = [
    ("mirror_odd.toml", ["[evolution] trials", "3 trials with [light] mirror = true"]),
    ("backwards.toml", ["[light] distance", "needs low <= high, got [0.7, 0.4]"]),
    ("at_the_eye.toml", ["[light] distance", "at least 1 mm from the eye"]),
    ("long_episode.toml", ["[evolution] episode_seconds", "5e+10 control steps", "float32 clock"]),
    ("numb.toml", ["numb.toml: [brain] amplitude", "no genome could move the fish", "nothing to evolve"]),
    ("limp.toml", ["limp.toml: [muscles] stiffness", "pull with no force", "nothing to evolve"]),
    ("held_out.toml", ["needs about", "10,000,000 fish", "fewer [light] held_out"]),
    ("wide.toml", ["needs about", "the cma_es strategy's state", "[evolution] separable = true"]),
    ("many_trials.toml", ["40,000,000 fish (population x trials)", "lower [evolution] population"]),
]


@pytest.mark.parametrize("scene, words", EVOLVE_SCENES, ids=[s for s, _ in EVOLVE_SCENES])
def test_evolve_refuses_a_run_that_cannot_fit_or_can_do_nothing(place, capsys, monkeypatch, scene, words):
    """Refused before any work and before the run directory is made: sizes by their memory,
    rules the docs state, a brain or muscles that cannot move the fish."""
    before = listing(place)
    rc, out, err = run_cli(["evolve", scene, "--out", "fresh/run", "--quiet"], place, capsys, monkeypatch)
    assert rc == 2 and out == ""
    assert_one_line(err, *words)
    assert listing(place) == before


def test_evolve_refuses_a_scene_that_would_make_every_genome_unstable(place, capsys, monkeypatch):
    rc, _, err = run_cli(["evolve", "seek_dt.toml", "--out", "fresh"], place, capsys, monkeypatch)
    assert rc == 2
    assert_one_line(err, "[solver] dt", "0.1 s")
    assert not (place / "fresh").exists()


EXPORT = [
    (["traj.npz", "--usd", "o/x.usda", "--fish", "4-2"], ["--fish '4-2'", "runs backwards", "2-4"]),
    (["traj.npz", "--usd", "o/x.usda", "--fish", "0-99999999999"], ["--fish", "outside", "0..4"]),
    (["traj.npz", "--usd", "o/x.usda", "--fish", "7"], ["--fish '7'", "0..4"]),
    (["traj.npz", "--usd", "o/x.usda", "--fish", "two"], ["--fish 'two'", "not an index"]),
    (["traj.npz", "--usd", "o/x.usda", "--fps", "0"], ["--fps 0.0"]),
    (["traj.npz", "--usd", "o/x.usda", "--fps", "nan"], ["--fps nan"]),
    (["traj.npz", "--usd", "o/x.usda", "--layout", "voxels"], ["--layout", "invalid choice"]),
    (["traj.npz", "--usd", "o/x.obj"], ["--usd o/x.obj", ".usdc"]),
    (["nowhere.npz", "--usd", "o/x.usda"], ["nowhere.npz", "not a readable trajectory"]),
    (["a_file", "--usd", "o/x.usda"], ["a_file", "not a readable trajectory"]),
    (["unfinished", "--usd", "o/x.usda"], ["unfinished", "not a warpfish run directory", "no best.npz"]),
    (["run", "--usd", "o/x.usda", "--fish", "0-30"], ["--fish '0-30'", "0..19"]),
    (["run", "--usd", "o/x.usda", "--device", "bogus"], ["--device 'bogus'"]),
    (["traj.npz", "--usd", "o/x.usda", "--fps", "1e6"], ["--fps 1000000.0", "faster than the 50 frames/s of traj.npz"]),
    (["run", "--usd", "o/x.usda", "--fps", "1e6"], ["--fps 1000000.0", "faster than the 50 frames/s", "champion"]),
    (["no_such_run/", "--usd", "o/x.usda"], ["no_such_run", "no such file"]),
]


MOVIE = [
    (["no_such_run"], ["no_such_run: no such run directory"]),
    (["unfinished"], ["unfinished: not a warpfish run directory (no best.npz, no checkpoint.npz)"]),
    (["seek.toml"], ["seek.toml: is a file, not a run directory"]),
    (["stopped"], ["stopped: the run has not finished", "holds generation 2 of 2", "--resume"]),
    (["run", "--fps", "1000"], ["--fps 1000.0", "faster than the 50 frames/s of the champion's replay"]),
    (["run", "--fps", "0"], ["--fps: must be a finite number > 0"]),
    (["run", "--out", "run/c.txt"], ["--out run/c.txt", ".gif or .mp4"]),
]


@pytest.mark.parametrize("args, words", MOVIE, ids=[" ".join(a) for a, _ in MOVIE])
def test_movie_refuses_what_is_no_finished_run(place, capsys, monkeypatch, args, words):
    if not (place / "stopped").exists():  # a run stopped before its end: a checkpoint, no best.npz
        (place / "stopped").mkdir()
        for name in ("checkpoint.npz", "scene.json", "log.csv"):
            (place / "stopped" / name).write_bytes((place / "run" / name).read_bytes())
    before = listing(place)
    rc, out, err = run_cli(["movie", *args], place, capsys, monkeypatch)
    assert rc == 2 and out == ""
    assert_one_line(err, *words)
    assert listing(place) == before


@pytest.mark.parametrize("args, words", EXPORT, ids=[" ".join(a) for a, _ in EXPORT])
def test_export_refuses_bad_values(place, capsys, monkeypatch, args, words):
    before = listing(place)
    rc, out, err = run_cli(["export", *args], place, capsys, monkeypatch)
    assert rc == 2 and out == ""
    assert_one_line(err, *words)
    assert listing(place) == before


ANALYZE = [
    (["--window", "0"], ["--window 0.0", "> 0"]),
    (["--window", "-1"], ["--window -1.0"]),
    (["--window", "nan"], ["--window nan"]),
    (["--window", "0.001"], ["--window 0.001", "at least 3"]),
    (["--plot-fish", "-1"], ["--plot-fish -1", "0..4"]),
    (["--plot-fish", "99"], ["--plot-fish 99", "0..4"]),
]


@pytest.mark.parametrize("extra, words", ANALYZE, ids=[" ".join(a) for a, _ in ANALYZE])
def test_analyze_refuses_bad_values(place, capsys, monkeypatch, extra, words):
    before = listing(place)
    rc, out, err = run_cli(["analyze", "traj.npz", "--out", "kin", *extra], place, capsys, monkeypatch)
    assert rc == 2 and out == ""
    assert_one_line(err, *words)
    assert listing(place) == before


@pytest.mark.parametrize(
    "args, words",
    [
        (["schema", "--bogus"], ["unrecognized arguments: --bogus"]),
        ([], ["required: command"]),
        (["swim"], ["invalid choice: 'swim'"]),
        (["analyze", "nowhere.npz"], ["nowhere.npz", "not a readable trajectory"]),
        # a device (or a pipe) is never read: /dev/zero would be read until memory runs out
        (["analyze", "/dev/zero"], ["/dev/zero: not a readable trajectory (not a regular file)"]),
        (["simulate", "/dev/zero", "--out", "o"], ["/dev/zero: not a regular file"]),
        (["export", "/dev/zero", "--usd", "o/x.usda"], ["/dev/zero: not a readable trajectory"]),
    ],
)
def test_other_usage_errors_are_one_line(place, capsys, monkeypatch, args, words):
    rc, out, err = run_cli(args, place, capsys, monkeypatch)
    assert rc == 2 and out == ""
    assert_one_line(err, *words)


def test_debug_shows_the_traceback(place, capsys, monkeypatch):
    monkeypatch.setattr(wp.config, "log_level", wp.config.log_level)  # --debug turns Warp's log on
    rc, _, err = run_cli(["simulate", "dt.toml", "--out", "o", "--debug"], place, capsys, monkeypatch)
    assert rc == 2 and "Traceback" in err and "SceneError" in err
    assert err.strip().splitlines()[-1].startswith("warpfish: dt.toml: [solver] dt")
    monkeypatch.setenv("WARPFISH_DEBUG", "1")
    rc, _, err = run_cli(["simulate", "dt.toml", "--out", "o"], place, capsys, monkeypatch)
    assert rc == 2 and "Traceback" in err
    assert not (place / "o").exists()


def test_a_run_whose_every_genome_is_unstable_fails_loudly(place, tmp_path, capsys, monkeypatch):
    """Every genome non-finite (forced: no valid scene gets there any more): exit 1, one line
    saying so, no best.npz, and the run directory it made is gone again."""
    from warpfish import evolve as evolve_module

    def all_unstable(result, trials, kind="final", contact_penalty=0.0):
        n = len(result.unstable) // trials
        return np.full(n, -np.inf), np.ones(n, bool)

    monkeypatch.setattr(evolve_module, "fitness_from", all_unstable)
    (tmp_path / "seek.toml").write_text(seek_text(CLI_RUN))
    rc, out, err = run_cli(["evolve", "seek.toml", "--out", "runs/bad", "--quiet"], tmp_path, capsys, monkeypatch)
    assert rc == 1 and out == ""
    assert_one_line(err, "warpfish: unstable:", "every genome of generation 0", "no champion written")
    assert listing(tmp_path) == ["seek.toml"]


def test_an_unstable_simulation_writes_nothing_and_exits_1(tmp_path, capsys, monkeypatch):
    sim = importlib.import_module("warpfish.simulate")  # (warpfish.simulate is also the function)

    real = sim.simulate

    def blows_up(*args, **kw):
        traj = real(*args, **kw)
        traj.plate_pos[5:, 1] = np.nan  # fish 1 from frame 5 on
        return traj

    monkeypatch.setattr(sim, "simulate", blows_up)
    args = ["simulate", "fukumoto2009.toml", "--out", "o", "--fish", "2", "--seconds", "0.1"]
    rc, out, err = run_cli(args, tmp_path, capsys, monkeypatch)
    assert rc == 1 and out == ""
    assert_one_line(err, "unstable", "fish 1 became unstable", "t = 0.05 s", "nothing written")
    assert listing(tmp_path) == []


def test_ctrl_c_in_simulate_says_nothing_was_written(tmp_path, capsys, monkeypatch):
    sim = importlib.import_module("warpfish.simulate")  # (warpfish.simulate is also the function)

    def interrupted(*args, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(sim, "simulate", interrupted)
    rc, _, err = run_cli(["simulate", "fukumoto2009.toml", "--out", "o"], tmp_path, capsys, monkeypatch)
    assert rc == 130
    assert_one_line(err, "interrupted; nothing was written")
    assert listing(tmp_path) == []


def test_ctrl_c_stops_evolve_with_the_checkpoint_saved_and_resumable(tmp_path):
    """SIGINT to a running evolution: exit 130, one line naming the checkpoint and how to resume
    (no traceback), the lock released; the resume then finishes the run."""
    import signal

    from warpfish.checkpoint import load_checkpoint

    (tmp_path / "seek.toml").write_text(seek_text(CLI_RUN, generations=400))
    cmd = [sys.executable, "-m", "warpfish", "evolve", "seek.toml", "--out", "run", "--quiet"]
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ckpt = tmp_path / "run" / "checkpoint.npz"
    wait_for_generation(proc, ckpt, 2)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    done = load_checkpoint(ckpt)["generation"]
    line = assert_one_line(err, "interrupted;", str(ckpt.relative_to(tmp_path)), f"generation {done} of 400")
    assert line.endswith("warpfish evolve seek.toml --out run --resume --generations 400")
    assert out == "" and not (tmp_path / "run" / ".warpfish.lock").exists()
    resumed = subprocess.run([*cmd, "--resume", "--generations", str(done + 1)], cwd=tmp_path, env=ENV,
                             capture_output=True, text=True, timeout=300)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    assert load_checkpoint(ckpt)["generation"] == done + 1 and (tmp_path / "run" / "best.npz").exists()


def test_resume_with_another_scene_is_refused(place, tmp_path, capsys, monkeypatch):
    import shutil

    shutil.copytree(place / "run", tmp_path / "run")
    (tmp_path / "other.toml").write_text(seek_text(CLI_RUN).replace("noise = 0.02", "noise = 0.05"))
    before = {p: p.read_bytes() for p in (tmp_path / "run").iterdir()}
    rc, _, err = run_cli(["evolve", "other.toml", "--out", "run", "--resume", "--quiet"], tmp_path, capsys, monkeypatch)
    assert rc == 2
    assert_one_line(err, "the scene given is not the run's", "[sensor] noise 0.02 in the run, 0.05 given", "scene.json")
    assert {p: p.read_bytes() for p in (tmp_path / "run").iterdir()} == before
    # the run's own scene.json resumes it (and may extend it)
    args = ["evolve", "run/scene.json", "--out", "run", "--resume", "--quiet", "--generations", "3"]
    rc, out, _ = run_cli(args, tmp_path, capsys, monkeypatch)
    assert rc == 0 and "after 3 generations" in out


def test_cli_workers_zero_means_what_the_scene_key_means(place, tmp_path, capsys, monkeypatch):
    """--workers 0 and [evolution] workers = 0 both ask for the default (one per CPU core on the
    CPU); --workers N overrides the scene's key."""
    from warpfish import evolve as evolve_module

    seen = []
    real = evolve_module.GenerationEvaluator

    def recording(scene, population, trials, device, workers=1, ray=None):
        seen.append(workers)
        return real(scene, population, trials, device, 1, ray)

    monkeypatch.setattr(evolve_module, "GenerationEvaluator", recording)
    (tmp_path / "seek.toml").write_text(seek_text(CLI_RUN, generations=1, workers=0))
    cores = max(1, os.cpu_count() or 1)
    for i, extra in enumerate([[], ["--workers", "0"], ["--workers", "3"]]):
        args = ["evolve", "seek.toml", "--out", f"r{i}", "--quiet", *extra]
        rc, _, err = run_cli(args, tmp_path, capsys, monkeypatch)
        assert rc == 0, err
    assert seen == [cores, cores, 3]
    assert json.loads((tmp_path / "r2" / "scene.json").read_text())["evolution"]["workers"] == 3


def test_a_killed_exports_temporary_file_is_cleaned_up(place, tmp_path, capsys, monkeypatch):
    """A SIGKILLed export leaves .NAME.PID.tmp.SUFFIX beside its target: the next export into
    that folder removes those of dead processes (and of its own, reused, id), not live ones."""
    out = tmp_path / "usd"
    out.mkdir()
    dead = out / ".fish.4194999.tmp.usda"  # beyond Linux's pid_max: no such process
    reused = out / f".fish.{os.getpid()}.tmp.usdc"
    live = out / f".fish.{os.getppid()}.tmp.usdc"
    for p in (dead, reused, live):
        p.write_text("#usda 1.0\n(partial")
    rc, _, err = run_cli(["export", str(place / "traj.npz"), "--usd", "usd/fish.usda"], tmp_path, capsys, monkeypatch)
    assert rc == 0, err
    assert sorted(p.name for p in out.iterdir()) == sorted(["fish.usda", live.name])


def test_a_failed_atomic_write_keeps_the_old_file_and_no_temporary_one(tmp_path):
    """Every writer goes through atomic_write: the temporary file has the target's suffix, and a
    writer that fails leaves the old file as it was and nothing beside it."""
    from warpfish.outputs import atomic_write

    target = tmp_path / "t.npz"
    atomic_write(target, lambda tmp: np.savez(tmp, a=np.arange(3)), durable=True)
    assert np.array_equal(np.load(target)["a"], np.arange(3))

    def fail(tmp):
        assert tmp.suffix == ".npz" and tmp.parent == tmp_path
        tmp.write_bytes(b"partial")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        atomic_write(target, fail)
    assert np.array_equal(np.load(target)["a"], np.arange(3))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.npz"]


def test_kinematics_json_is_strict_json(place, tmp_path, capsys, monkeypatch):
    """A fish that does not beat has no stride and an undefined Strouhal number: null, not NaN."""
    scene = warpfish.load_scene("fukumoto2009.toml")
    traj = warpfish.simulate(
        warpfish.build_model(scene, "cpu"), scene, 0.3, fish_count=2, amplitude=np.array([0.0, 0.1])
    )
    traj.save(tmp_path / "t.npz")
    rc, _, err = run_cli(["analyze", "t.npz", "--out", "k"], tmp_path, capsys, monkeypatch)
    assert rc == 0, err
    text = (tmp_path / "k" / "kinematics.json").read_text()

    def refuse(name):
        raise AssertionError(f"{name} in kinematics.json")

    doc = json.loads(text, parse_constant=refuse)
    still = doc["fish"][0]
    assert still["stride_bl"] is None and still["frequency"] == 0.0
    assert all(v is None or math.isfinite(v) for row in doc["fish"] for v in row.values())


def test_usd_time_codes_are_the_frame_rate_exactly(place, tmp_path, capsys, monkeypatch):
    from pxr import Usd

    scene = warpfish.load_scene("fukumoto2009.toml")
    traj = warpfish.simulate(warpfish.build_model(scene, "cpu"), scene, 0.5, fps=100.0)
    assert 1.0 / np.median(np.diff(traj.time)) == 99.99999999999991  # the float noise this is about
    traj.save(tmp_path / "t.npz")
    rc, _, err = run_cli(["export", "t.npz", "--usd", "t.usda"], tmp_path, capsys, monkeypatch)
    assert rc == 0, err
    stage = Usd.Stage.Open(str(tmp_path / "t.usda"))
    assert stage.GetTimeCodesPerSecond() == 100.0 == stage.GetFramesPerSecond()


def test_progress_shows_on_stderr_unless_quiet(tmp_path, capsys, monkeypatch):
    from warpfish.progress import SimulationProgress

    monkeypatch.setattr(SimulationProgress, "DELAY", 0.0)
    monkeypatch.setattr(SimulationProgress, "INTERVAL", 0.0)
    args = ["simulate", "fukumoto2009.toml", "--seconds", "0.05", "--fps", "100"]
    rc, out, err = run_cli([*args, "--out", "a"], tmp_path, capsys, monkeypatch)
    assert rc == 0 and "substep 100/100" in err and "fish-substeps/s" in err and err.endswith("\n")
    assert len(out.strip().splitlines()) == 1
    rc, out, err = run_cli([*args, "--out", "b", "--quiet"], tmp_path, capsys, monkeypatch)
    assert rc == 0 and err == ""


def test_commands_print_only_their_summary(tmp_path):
    """No Warp banner, no module-load lines, no driver notice: simulate prints its one summary
    line (a fresh process: the first Warp start-up is the one that talks)."""
    cmd = [sys.executable, "-m", "warpfish", "simulate", "fukumoto2009.toml", "--seconds", "0.05", "--out", "o"]
    run = subprocess.run(cmd, cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stderr == ""
    assert len(run.stdout.splitlines()) == 1 and run.stdout.startswith("tail/head amplitude ratio")
    debug = subprocess.run([sys.executable, "-m", "warpfish", "schema", "--debug"], cwd=tmp_path, env=ENV,
                           capture_output=True, text=True, timeout=300)  # fmt: skip
    assert debug.returncode == 0 and "Warp 1.19.0 initialized" in debug.stdout  # --debug: Warp's own log


def test_the_usd_docs_examples_run_on_what_the_step_before_writes(tmp_path, capsys, monkeypatch):
    """docs/usd.md: the simulate line, then the export of its trajectory with --fish 0,2-4 (run
    as written, simulating 0.2 s instead of 4)."""
    block = (ROOT / "docs" / "usd.md").read_text().split("```bash")[1].split("```")[0]
    lines = [ln.split("#")[0].split() for ln in block.splitlines() if ln.startswith("warpfish ")]
    simulate = next(ln for ln in lines if ln[1] == "simulate")
    export = next(ln for ln in lines if ln[1] == "export" and "--fish" in ln)
    monkeypatch.chdir(tmp_path)  # scenes/fukumoto2009.toml is not here: the installed one is found
    assert warpfish.cli.main([*simulate[1:], "--seconds", "0.2"]) == 0
    assert warpfish.cli.main(export[1:]) == 0, capsys.readouterr().err
    assert "4 fish" in capsys.readouterr().out


def test_sigterm_to_the_process_group_stops_evolve_like_ctrl_c(tmp_path):
    """SIGTERM, as a batch scheduler sends it to the whole job (the manager and its worker
    processes): exit 143, one line naming the checkpoint and the command that resumes it, no
    lock left, the workers gone with it."""
    import signal

    from warpfish.checkpoint import load_checkpoint

    (tmp_path / "seek.toml").write_text(seek_text(CLI_RUN, generations=400, workers=2))
    cmd = [sys.executable, "-m", "warpfish", "evolve", "seek.toml", "--out", "run", "--quiet", "--seed", "5"]
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)  # fmt: skip
    ckpt = tmp_path / "run" / "checkpoint.npz"
    wait_for_generation(proc, ckpt, 2)
    os.killpg(proc.pid, signal.SIGTERM)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    done = load_checkpoint(ckpt)["generation"]
    line = assert_one_line(err, "warpfish: stopped by SIGTERM;", f"run/checkpoint.npz holds generation {done} of 400")
    assert line.endswith("warpfish evolve seek.toml --out run --seed 5 --resume --generations 400")
    assert out == "" and not (tmp_path / "run" / ".warpfish.lock").exists()
    import time

    deadline = time.time() + 30  # nothing of the job is left running (the workers end with it)
    while time.time() < deadline:
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        raise AssertionError("a process of the stopped job is still running")


def test_sigterm_in_simulate_writes_nothing_and_leaves_no_directory(tmp_path, capsys, monkeypatch):
    import signal
    import time

    sim = importlib.import_module("warpfish.simulate")  # (warpfish.simulate is also the function)

    def terminated(*args, **kw):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(10)  # the handler raises first

    monkeypatch.setattr(sim, "simulate", terminated)
    rc, out, err = run_cli(["simulate", "fukumoto2009.toml", "--out", "o/deep"], tmp_path, capsys, monkeypatch)
    assert rc == 143 and out == ""
    assert_one_line(err, "warpfish: stopped by SIGTERM; nothing was written")
    assert listing(tmp_path) == []
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # main() gave the default back


def test_a_run_whose_genomes_all_tie_says_so(tmp_path, capsys, monkeypatch):
    """Every genome of a generation scoring the same (the fish does not depend on its genome):
    one note, once, not a silent 'reached 0 %'."""
    from warpfish import evolve as evolve_module

    def tied(result, trials, kind="final", contact_penalty=0.0):
        n = len(result.unstable) // trials
        return np.full(n, 2e-8), np.zeros(n, bool)

    monkeypatch.setattr(evolve_module, "fitness_from", tied)
    (tmp_path / "seek.toml").write_text(seek_text(CLI_RUN, generations=3))
    rc, out, err = run_cli(["evolve", "seek.toml", "--out", "run", "--quiet"], tmp_path, capsys, monkeypatch)
    assert rc == 0, err
    assert_one_line(
        err, "warpfish: note: generation 0: every genome scored the same fitness (2e-08", "nothing to choose"
    )


def test_the_progress_line_says_what_runs_and_times_from_the_work_done(tmp_path, capsys, monkeypatch):
    """Before generation 0 ends the line says the kernels are loading (compiled on a first run
    only); the time left leaves out the first generation, which also paid for that."""
    from warpfish import progress

    assert progress.eta_seconds([], 5) is None
    assert progress.eta_seconds([4.0], 5) == 20.0
    assert progress.eta_seconds([30.0, 1.0, 3.0], 10) == 20.0  # generation 0's 30 s left out
    assert [progress.duration(s) for s in (None, 45, 725, 12000, 5e5)] == ["--", "45s", "12m05s", "3h20m", "5.8d"]
    monkeypatch.setattr(progress.Ticker, "DELAY", 0.0)
    monkeypatch.setattr(progress.Ticker, "INTERVAL", 0.01)
    (tmp_path / "seek.toml").write_text(seek_text(CLI_RUN))
    rc, out, err = run_cli(["evolve", "seek.toml", "--out", "run"], tmp_path, capsys, monkeypatch)
    assert rc == 0, err
    assert "gen 0/2: loading the kernels (compiled on the first run only, up to a minute): " in err
    assert "gen 2/2 best" in err and "eta" in err and "choosing the champion" in err
    assert out.startswith("champion fitness")


def test_top_level_help_is_plain_text(capsys):
    with pytest.raises(SystemExit):
        warpfish.cli.build_parser().parse_args(["--help"])
    text = capsys.readouterr().out
    assert "``" not in text and ":class:" not in text
    assert '"warpfish: ...", on stderr' in text and "SIGTERM with 143" in text.replace("\n", " ")


def test_log_csv_columns_are_documented():
    from warpfish.evolve import LOG_FIELDS

    row = next(ln for ln in (ROOT / "docs" / "scene.md").read_text().splitlines() if ln.startswith("| `log.csv`"))
    missing = [name for name in LOG_FIELDS if f"`{name}`" not in row]
    assert missing == [], missing


def test_fitness_png_keeps_its_legend_off_the_curves(tmp_path, monkeypatch):
    from warpfish import plots

    figures = []
    monkeypatch.setattr(plots, "_save", lambda fig, path: figures.append(fig))
    rows = [{"generation": g, "best": 0.9, "median": 0.0, "validation": 0.5, "unstable": 0} for g in range(30)]
    plots.plot_fitness(rows, tmp_path / "f.png")
    fig = figures[0]
    fig.tight_layout()
    fig.canvas.draw()
    ax = fig.axes[0]
    legend = ax.get_legend().get_window_extent()
    assert legend.y1 <= ax.get_window_extent().y0  # below the axes, where no curve is drawn
    plots._pyplot().close(fig)
