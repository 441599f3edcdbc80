"""The wheel: built from a clean copy of the source, installed into a fresh venv, run from another directory.

The fresh venv borrows this environment's dependencies (torch, lightning, ...) through a ``.pth``
line, so nothing is downloaded except the build backend; sigp_torch itself comes from the wheel
only (the editable install of this checkout is not visible there).
"""
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
IGNORE = shutil.ignore_patterns(".git", ".venv*", "build", "dist", "*.egg-info", "__pycache__", "out",
                                "lightning_logs", ".pytest_cache", ".hypothesis", "*.pyc", "file.log")

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "sigp_torch", "training", "checkpoints", "configs"):
        p = ROOT / name
        (shutil.copytree(p, src / name, ignore=IGNORE) if p.is_dir() else shutil.copy2(p, src / name))
    dist = tmp / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(dist), str(src)],
                   check=True, capture_output=True, text=True)
    wheel = next(dist.glob("sigp_torch-*.whl"))
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               check=True, capture_output=True, text=True).stdout.strip())
    (site / "_deps_from_test_env.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps", str(wheel)],
                   check=True, capture_output=True, text=True)
    work = tmp / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "SIGP_DEFAULT_CHECKPOINT",
                                                            "SIGP_SCENARIO_DIR", "SIGP_ETH_UCY_DIR")}
    env["PATH"] = str(venv / "bin") + os.pathsep + env.get("PATH", "")
    env["OMP_NUM_THREADS"] = "1"
    return {"wheel": wheel, "py": py, "cwd": work, "env": env, "site": site}


def _run(inst, *args, timeout=300):
    res = subprocess.run(list(args), cwd=inst["cwd"], env=inst["env"], capture_output=True, text=True,
                         timeout=timeout)
    assert res.returncode == 0, f"{args}: exit {res.returncode}\n{res.stdout[-2000:]}\n{res.stderr[-3000:]}"
    return res


def test_wheel_contents(installed):
    names = zipfile.ZipFile(installed["wheel"]).namelist()
    tops = {n.split("/")[0] for n in names}
    assert tops == {"sigp_torch", "sigp_torch-0.1.0.dist-info"}, tops  # no top-level "training"
    for need in ("sigp_torch/py.typed", "sigp_torch/checkpoints/default.pt", "sigp_torch/configs/train/base.yaml",
                 "sigp_torch/configs/scenarios/circle_crossing.yaml", "sigp_torch/configs/robots/default.yaml",
                 "sigp_torch/training/cli.py"):
        assert need in names, need
    code = "".join(zipfile.ZipFile(installed["wheel"]).read(n).decode() for n in names if n.endswith(".py"))
    assert "/work/" not in code and "/home/" not in code  # no machine's absolute path


def test_installed_package_is_the_wheels(installed):
    res = _run(installed, str(installed["py"]), "-c",
               "import sigp_torch, importlib.util, json; from sigp_torch.checkpoint import default_checkpoint_path;"
               "print(json.dumps([sigp_torch.__file__, str(default_checkpoint_path()),"
               " importlib.util.find_spec('training') is None]))")
    mod, ckpt, no_training = json.loads(res.stdout)
    assert mod.startswith(str(installed["site"])) and ckpt.startswith(str(installed["site"])) and no_training


def test_readme_commands_run_from_another_directory(installed):
    out = _run(installed, "sigp", "plan", "--checkpoint", "default", "--json")
    assert len(json.loads(out.stdout)["velocity"]) == 2
    out = _run(installed, "sigp", "evaluate", "--split", "zara1", "--stride", "50")
    assert "constant" in out.stdout.lower() or "cv" in out.stdout.lower()
    _run(installed, "sigp", "export", "--out", "planner.pt")
    res = _run(installed, str(installed["py"]), "-c",
               "import torch; m = torch.jit.load('planner.pt'); print(m.max_speed, m.robot_radius, m.safety_margin)")
    assert res.stdout.split() == ["1.0", "0.3", "0.2"]  # the default robot, never a pedestrian's robot side
    _run(installed, "sigp", "export", "--robot", "differential_drive", "--out", "dd.pt")
    out = _run(installed, "sigp", "simulate", "--scenario", "circle_crossing", "--episodes", "1", "--max-steps", "5",
               "--json", "res.json")
    assert (installed["cwd"] / "res.json").is_file()
    _run(installed, "sigp", "train", "fit", "--config", "train/tiny.yaml", "--trainer.max_epochs=1",
         "--trainer.enable_progress_bar=false", "--model.export_path=tiny.pt", timeout=600)
    assert (installed["cwd"] / "tiny.pt").is_file()
