"""`topp-service kubernetes`: the manifests it prints are valid Kubernetes 1.30 objects (the schemas
kubernetes-validate ships, strict: no unknown field) and say what a fleet of this service needs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import kubernetes_validate
import pytest
import yaml

from service.cli import main
from service.kubernetes import PARENT_RSS_MB, WORKER_PEAK_RSS_MB, WORKER_WARM_RSS_MB
from service.settings import Settings

ROOT = Path(__file__).resolve().parents[2]
IMAGE = "registry.example.com/topp-service:0.1.0"
KUBERNETES = "1.30.0"


def printed(capsys, *args: str) -> dict[str, dict]:
    main(["kubernetes", "--image", IMAGE, *args])
    out = capsys.readouterr().out
    documents = [doc for doc in yaml.safe_load_all(out) if doc is not None]
    for doc in documents:
        kubernetes_validate.validate(doc, KUBERNETES, strict=True)
    kinds = {doc["kind"]: doc for doc in documents}
    assert len(kinds) == len(documents) == 4
    return kinds


def mib(quantity: str) -> int:
    assert quantity.endswith("Mi"), quantity
    return int(quantity[:-2])


@pytest.mark.parametrize("workers", [1, 2, 4])
def test_manifests_are_valid_kubernetes_1_30_and_sized_per_worker(capsys, workers):
    kinds = printed(capsys, "--replicas", "3", "--workers", str(workers))
    assert set(kinds) == {"Deployment", "Service", "HorizontalPodAutoscaler", "PodDisruptionBudget"}
    deployment = kinds["Deployment"]
    pod = deployment["spec"]["template"]
    labels = pod["metadata"]["labels"]
    assert deployment["spec"]["selector"]["matchLabels"] == labels == kinds["Service"]["spec"]["selector"]
    assert kinds["PodDisruptionBudget"]["spec"] == {"maxUnavailable": 1, "selector": {"matchLabels": labels}}
    (container,) = pod["spec"]["containers"]
    assert container["image"] == IMAGE
    env = {e["name"]: e["value"] for e in container["env"]}
    assert env["TOPP_WORKERS"] == str(workers)
    resources = container["resources"]
    assert resources["requests"]["cpu"] == str(workers)
    request, limit = mib(resources["requests"]["memory"]), mib(resources["limits"]["memory"])
    assert PARENT_RSS_MB + workers * WORKER_WARM_RSS_MB <= request < limit
    assert limit >= PARENT_RSS_MB + workers * WORKER_PEAK_RSS_MB  # every worker at its peak at once
    assert env["TOPP_WORKER_MEMORY_MB"] == str(Settings.model_fields["worker_memory_mb"].default)


def test_deployment_probes_security_and_graceful_shutdown(capsys):
    kinds = printed(capsys)
    spec = kinds["Deployment"]["spec"]
    assert spec["replicas"] == 2
    pod = spec["template"]["spec"]
    (container,) = pod["containers"]
    assert container["readinessProbe"]["httpGet"] == {"path": "/readyz", "port": "http"}
    assert container["livenessProbe"]["httpGet"] == {"path": "/healthz", "port": "http"}
    startup = container["startupProbe"]
    assert startup["httpGet"]["path"] == "/healthz"
    assert startup["periodSeconds"] * startup["failureThreshold"] >= 60  # the workers' warm-up, with room
    assert pod["securityContext"]["runAsNonRoot"] is True and pod["securityContext"]["runAsUser"] == 10001
    assert container["securityContext"]["readOnlyRootFilesystem"] is True
    assert container["securityContext"]["allowPrivilegeEscalation"] is False
    (mount,) = container["volumeMounts"]
    (volume,) = pod["volumes"]
    assert mount["mountPath"] == "/tmp" and volume["name"] == mount["name"] and "emptyDir" in volume
    env = {e["name"]: float(e["value"]) for e in container["env"] if e["name"] != "TOPP_WORKERS"}
    pause = float(container["lifecycle"]["preStop"]["exec"]["command"][-1])
    assert pause > 0 and env["TOPP_SHUTDOWN_DRAIN_S"] > 0
    assert env["TOPP_SOLVE_TIMEOUT_S"] == Settings.model_fields["solve_timeout_s"].default
    # the pause, the drain and a whole solve fit in the grace period
    assert pod["terminationGracePeriodSeconds"] > pause + env["TOPP_SHUTDOWN_DRAIN_S"] + env["TOPP_SOLVE_TIMEOUT_S"]
    port = kinds["Service"]["spec"]["ports"][0]
    assert port["targetPort"] == "http" and container["ports"][0] == {"name": "http", "containerPort": 8000,
                                                                      "protocol": "TCP"}


def test_autoscaler_keeps_n_to_4n_replicas_at_70_percent_cpu(capsys):
    hpa = printed(capsys, "--replicas", "3")["HorizontalPodAutoscaler"]
    assert hpa["apiVersion"] == "autoscaling/v2"
    assert hpa["spec"]["scaleTargetRef"] == {"apiVersion": "apps/v1", "kind": "Deployment", "name": "topp-service"}
    assert (hpa["spec"]["minReplicas"], hpa["spec"]["maxReplicas"]) == (3, 12)
    assert hpa["spec"]["metrics"] == [{"type": "Resource", "resource": {
        "name": "cpu", "target": {"type": "Utilization", "averageUtilization": 70}}}]


@pytest.mark.parametrize("args", [
    [],  # no --image
    ["--image"],
    ["--image", ""],
    ["--image", "two words"],
    ["--image", IMAGE, "--replicas", "0"],
    ["--image", IMAGE, "--replicas", "two"],
    ["--image", IMAGE, "--workers", "0"],
    ["--image", IMAGE, "--workers", "1.5"],
    ["--image", IMAGE, "--namespace", "x"],
])
def test_bad_arguments_exit_2_with_usage(capsys, args):
    with pytest.raises(SystemExit) as exit_:
        main(["kubernetes", *args])
    assert exit_.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "usage: topp-service" in captured.err


def test_the_command_exits_0_and_2_as_a_process():
    run = [sys.executable, "-m", "service.cli", "kubernetes"]
    good = subprocess.run([*run, "--image", IMAGE], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert good.returncode == 0, good.stderr
    assert len([d for d in yaml.safe_load_all(good.stdout) if d]) == 4
    bad = subprocess.run([*run, "--image", IMAGE, "--replicas", "-1"], cwd=ROOT, capture_output=True, text=True,
                         timeout=60)
    assert bad.returncode == 2 and bad.stdout == ""
