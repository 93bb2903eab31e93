"""The ``warpfish simulate`` command and the README's Python example."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np

import warpfish
import warpfish.cli

README = Path(__file__).resolve().parents[1] / "README.md"


def test_simulate_writes_the_documented_files(tmp_path, capsys):
    out = tmp_path / "out"
    args = ["simulate", "fukumoto2009.toml", "--seconds", "1", "--fish", "3", "--fps", "50", "--out", str(out)]
    args += ["--device", "cpu", "--phase-lag", "1.0", "--drive", "sine", "--usd", str(out / "fish.usdc")]
    assert warpfish.cli.main(args) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert re.search(r"tail/head amplitude ratio [0-9.]+", line)
    assert re.search(r"mean forward speed -?[0-9.]+ body lengths/s", line)
    assert re.search(r"constraint error [0-9.]+ mm", line)
    with np.load(out / "trajectory.npz", allow_pickle=False) as z:
        frames = z["time"].shape[0]
        assert frames == 51 and np.isclose(z["time"][-1], 1.0)
        assert z["plate_pos"].shape == (frames, 3, 12, 3)
        assert z["plate_quat"].shape == (frames, 3, 12, 4)
        np.testing.assert_allclose(np.linalg.norm(z["plate_quat"], axis=-1), 1.0, atol=1e-5)
        assert str(z["format"]) == "warpfish-trajectory-2"
        assert list(z["fish/plate_names"]) == [f"L{i}" for i in range(1, 7)] + [f"R{i}" for i in range(1, 7)]
        # the three fish have the same drive: they swim the same, 0.5 m apart along y
        np.testing.assert_allclose(z["plate_pos"][-1, 1] - z["plate_pos"][-1, 0], [[0, 0.5, 0]] * 12, atol=1e-5)
    from pxr import Usd, UsdValidation

    stage = Usd.Stage.Open(str(out / "fish.usdc"))
    errs = UsdValidation.ValidationContext(UsdValidation.ValidationRegistry().GetOrLoadAllValidators()).Validate(stage)
    assert [e.GetMessage() for e in errs if e.GetType() == UsdValidation.ValidationErrorType.Error] == []
    assert stage.GetPrimAtPath("/World/Fish_002/R6")  # 3 fish: the prims layout
    png = (out / "midline.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000


def test_console_script_runs_from_another_directory(tmp_path):
    """The installed command finds its packaged scene from any working directory."""
    exe = shutil.which("warpfish")
    assert exe, "the warpfish console script is not installed"
    run = subprocess.run(
        [exe, "simulate", "fukumoto2009.toml", "--seconds", "0.2", "--out", "o", "--device", "cpu"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "o" / "trajectory.npz").exists()


def test_readme_python_example_runs():
    """The README's Python API example (between the 'api-example' markers) runs and asserts."""
    text = README.read_text()
    m = re.search(r"<!-- api-example -->\s*```python\n(.*?)```", text, re.S)
    assert m, "README lost its API example"
    exec(compile(m.group(1), "README.md", "exec"), {})


def test_commands_default_to_the_gpu_where_warp_sees_one(monkeypatch):
    """No --device: cuda where Warp sees a GPU, the CPU where it sees none."""
    import warp as wp

    from warpfish.cli import default_device, resolve_device

    monkeypatch.setattr(wp, "get_cuda_device_count", lambda: 1)
    assert default_device() == "cuda" and resolve_device(None) == "cuda"
    monkeypatch.setattr(wp, "get_cuda_device_count", lambda: 0)
    assert default_device() == "cpu" and resolve_device(None) == "cpu"
