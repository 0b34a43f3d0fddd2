"""deploy/: every file loads and points at real flows, the Kubernetes spec runs the installed distributed's
current commands, the extras are declared, and `prefect deploy --all` makes the deployments of prefect.yaml."""
import ast
import re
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


def test_deploy_files_load_and_point_at_real_flows():
    import inspect

    from prefect.flows import load_flow_from_entrypoint

    doc = yaml.safe_load((REPO / "deploy" / "prefect.yaml").read_text())
    names = {d["name"] for d in doc["deployments"]}
    assert {"ingest-every", "process-on-demand"} <= names
    for deployment in doc["deployments"]:
        flow = load_flow_from_entrypoint(deployment["entrypoint"], use_placeholder_flow=False)
        accepted = set(inspect.signature(flow.fn).parameters)
        assert set(deployment.get("parameters", {})) <= accepted, deployment["name"]
        assert deployment["work_pool"]["name"] == "crustflow"
    ingest_every = next(d for d in doc["deployments"] if d["name"] == "ingest-every")
    assert ingest_every["schedules"][0]["interval"] > 0
    assert ingest_every["parameters"]["process_deployment"] == "process/process-on-demand"
    slurm = yaml.safe_load((REPO / "deploy" / "dask-slurm.yaml").read_text())["jobqueue"]["slurm"]
    assert {"cores", "processes", "memory", "walltime"} <= set(slurm) and slurm["cores"] % slurm["processes"] == 0
    k8s = yaml.safe_load((REPO / "deploy" / "dask-kubernetes.yaml").read_text())
    assert k8s["apiVersion"] == "kubernetes.dask.org/v1" and k8s["kind"] == "DaskCluster"
    worker = k8s["spec"]["worker"]["spec"]["containers"][0]
    assert worker["args"][:2] == ["dask", "worker"] and "--nthreads" in worker["args"]   # options: the test below
    ports = {p["port"] for p in k8s["spec"]["scheduler"]["service"]["ports"]}
    assert 8786 in ports
    compile((REPO / "deploy" / "slurm_cluster.py").read_text(), "slurm_cluster.py", "exec")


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


def test_prefect_deploy_all_creates_the_deployments_of_prefect_yaml(prefect_api, tmp_path):
    """`prefect deploy --all` as deploy/README.md says, against the session's loopback server: every deployment
    is created as written (flow, entrypoint, parameters, pool and queue, schedule, pull step)."""
    from tests.processes import BIN, clean_env

    doc = yaml.safe_load((REPO / "deploy" / "prefect.yaml").read_text())
    prefect_api.call("POST", "work_pools/", {"name": "crustflow", "type": "process"})
    out = subprocess.run([str(BIN / "prefect"), "--no-prompt", "deploy", "--all", "--prefect-file",
                          "deploy/prefect.yaml"], env=clean_env(tmp_path, prefect_api.api_url), cwd=REPO,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    flows = {f["id"]: f["name"] for f in prefect_api.call("POST", "flows/filter", {})}
    made = {d["name"]: d for d in prefect_api.deployments()}
    assert set(made) == {spec["name"] for spec in doc["deployments"]} == {"ingest-every", "process-on-demand",
                                                                           "train-on-demand"}
    for spec in doc["deployments"]:
        got = made[spec["name"]]
        module, function = spec["entrypoint"].rsplit(".", 1)
        assert got["entrypoint"] == spec["entrypoint"] and flows[got["flow_id"]] == function, got["entrypoint"]
        assert module.startswith("flows.")                  # imported by name, also on the dask workers
        assert got["parameters"] == spec["parameters"]
        assert set(spec["parameters"]) <= set(got["parameter_openapi_schema"]["properties"])
        assert (got["work_pool_name"], got["work_queue_name"]) == ("crustflow", spec["work_pool"]["work_queue_name"])
        assert got["pull_steps"] == doc["pull"]
    assert [s["schedule"]["interval"] for s in made["ingest-every"]["schedules"]] == [300.0]
    assert made["process-on-demand"]["schedules"] == [] and made["train-on-demand"]["schedules"] == []
    assert made["process-on-demand"]["job_variables"] == spec_of(doc, "process-on-demand")["work_pool"]["job_variables"]


def spec_of(doc: dict, name: str) -> dict:
    return next(spec for spec in doc["deployments"] if spec["name"] == name)


# declared though never imported: what a declared package needs at run time without requiring it
RUNTIME_ONLY = {"h5py": "the backend h5netcdf reads and writes with; h5netcdf does not require it"}


def _canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _imported_top_modules(*folders: Path) -> set[str]:
    names = set()
    for folder in folders:
        for path in folder.rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.Import):
                    names |= {alias.name.split(".")[0] for alias in node.names}
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names.add(node.module.split(".")[0])
    return names - set(sys.stdlib_module_names) - {"crustflow", "flows", "__future__"}


def test_the_dependencies_are_the_packages_the_code_imports():
    """Every package crustflow and flows import is declared, and every declared package is imported (or
    listed in RUNTIME_ONLY with the reason)."""
    from importlib.metadata import packages_distributions

    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    declared = set()
    for requirement in project["dependencies"]:
        name, _, extras = re.match(r"([A-Za-z0-9_.-]+)(\[([^\]]*)\])?", requirement).groups()
        declared |= {_canonical(name)} | {_canonical(e) for e in (extras or "").split(",") if e}
    dists = packages_distributions()
    used = {_canonical(d) for module in _imported_top_modules(REPO / "crustflow", REPO / "flows")
            for d in dists.get(module, [module])}
    assert used - declared == set(), "imported but not declared"
    assert declared - used - {"lazrs"} == set(RUNTIME_ONLY), "declared but never imported"   # lazrs: laspy's LAZ codec
