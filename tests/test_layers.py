"""The layer contract of pyproject.toml ([tool.importlinter]) holds, and it would catch a back-import."""
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LINT = str(Path(sys.executable).with_name("lint-imports"))


def _lint(root: Path) -> subprocess.CompletedProcess:
    env = {"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"}
    return subprocess.run([LINT, "--config", str(root / "pyproject.toml"), "--no-cache"], cwd=root, env=env,
                          capture_output=True, text=True, timeout=300)


def test_the_package_keeps_its_layers():
    run = _lint(REPO)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "0 broken" in run.stdout


def test_a_science_module_importing_a_stage_breaks_the_contract(tmp_path):
    for name in ("crustflow", "flows"):
        shutil.copytree(REPO / name, tmp_path / name, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(REPO / "pyproject.toml", tmp_path / "pyproject.toml")
    with open(tmp_path / "crustflow" / "fusion" / "maps.py", "a") as stream:
        stream.write("\nfrom ..pipeline import plan  # a deliberate back-import\n")
    run = _lint(tmp_path)
    assert run.returncode != 0
    assert "crustflow.fusion.maps -> crustflow.pipeline" in run.stdout
