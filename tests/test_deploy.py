"""deploy/: the Kubernetes spec runs the installed distributed's current commands; the extras are declared."""
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]


def _containers(doc):
    for role in ("worker", "scheduler"):
        for container in doc["spec"][role]["spec"]["containers"]:
            yield role, container


@pytest.mark.parametrize("role", ["worker", "scheduler"])
def test_kubernetes_spec_uses_the_installed_dask_commands(role):
    doc = yaml.safe_load((REPO / "deploy" / "dask-kubernetes.yaml").read_text())
    [args] = [c["args"] for r, c in _containers(doc) if r == role]
    assert args[:2] == ["dask", role]                       # `dask-worker` / `dask-scheduler` are gone
    help_text = subprocess.run([sys.executable, "-m", "dask", role, "--help"], capture_output=True, text=True,
                               timeout=120)
    assert help_text.returncode == 0, help_text.stderr
    for option in (a for a in args[2:] if str(a).startswith("--")):
        assert option in help_text.stdout, f"`dask {role}` has no option {option}"


def test_slurm_and_kubernetes_extras_are_declared():
    extras = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    assert any(req.startswith("dask-jobqueue") for req in extras["slurm"])
    assert any(req.startswith("dask-kubernetes") for req in extras["k8s"])
