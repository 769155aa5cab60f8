"""Kubernetes manifests of a fleet of replicas (``topp-service kubernetes``): Deployment, Service,
HorizontalPodAutoscaler and PodDisruptionBudget, as plain dicts.

Sizes come from measurements of this service (README, "Running in production"): the server process
~170 MB RSS, a warmed solver worker ~180 MB, a worker on the largest request within the caps
~660 MB. Times come from the settings' defaults (service/settings.py), which the Deployment pins
in the container's environment, so that the grace period and the running service agree.

``to_yaml`` writes each document as indented JSON, which is YAML: no YAML library is needed.
"""

from __future__ import annotations

import json
import math

from .settings import Settings

NAME = "topp-service"
PORT = 8000
SECURITY_UID = 10001  # the image's numeric USER

PARENT_RSS_MB = 170
WORKER_WARM_RSS_MB = 180
WORKER_PEAK_RSS_MB = 660
MEMORY_HEADROOM = 1.25  # over every worker at its peak at once: fragmentation, a larger request mix
MEMORY_STEP_MB = 64

PRESTOP_PAUSE_S = 5  # endpoints and load balancers stop sending before SIGTERM
SHUTDOWN_DRAIN_S = 5  # then /readyz answers 503 while requests are still served (for LBs that poll it)
GRACE_MARGIN_S = 10  # the last solves finish, the workers are stopped
CPU_TARGET_PERCENT = 70


def _default(name: str):
    return Settings.model_fields[name].default


def memory_mb(workers: int) -> tuple[int, int]:
    """(request, limit) in MiB of a pod of ``workers`` solver workers: the request what it holds warmed,
    the limit every worker at the peak of an in-cap request at once, with headroom."""

    def step(mb: float) -> int:
        return MEMORY_STEP_MB * math.ceil(mb / MEMORY_STEP_MB)

    request = step(PARENT_RSS_MB + workers * WORKER_WARM_RSS_MB)
    limit = step(MEMORY_HEADROOM * (PARENT_RSS_MB + workers * WORKER_PEAK_RSS_MB))
    return request, limit


def grace_period_s(solve_timeout_s: float) -> int:
    """The pause, the drain, a solve's whole budget, and a margin."""
    return math.ceil(PRESTOP_PAUSE_S + SHUTDOWN_DRAIN_S + solve_timeout_s + GRACE_MARGIN_S)


def manifests(image: str, replicas: int = 2, workers: int = 2) -> list[dict]:
    labels = {"app.kubernetes.io/name": NAME}
    solve_timeout_s = _default("solve_timeout_s")
    request_mb, limit_mb = memory_mb(workers)
    env = {
        # Not the CPU count: in a container os.cpu_count() is the node's, not the pod's share.
        "TOPP_WORKERS": str(workers),
        "TOPP_SOLVE_TIMEOUT_S": f"{solve_timeout_s:g}",
        "TOPP_SHUTDOWN_DRAIN_S": f"{SHUTDOWN_DRAIN_S:g}",
        "TOPP_WORKER_MEMORY_MB": str(_default("worker_memory_mb")),
    }

    def probe(path: str, period: int, failures: int, timeout: int) -> dict:
        return {"httpGet": {"path": path, "port": "http"}, "periodSeconds": period, "timeoutSeconds": timeout,
                "failureThreshold": failures}

    container = {
        "name": NAME,
        "image": image,
        "ports": [{"name": "http", "containerPort": PORT, "protocol": "TCP"}],
        "env": [{"name": k, "value": v} for k, v in env.items()],
        # CPU: one core per worker; no CPU limit, whose throttling would stretch solves past their budget.
        "resources": {
            "requests": {"cpu": str(workers), "memory": f"{request_mb}Mi"},
            "limits": {"memory": f"{limit_mb}Mi"},
        },
        # The server listens only once its workers are warm: up to the pool's 120 s start timeout.
        "startupProbe": probe("/healthz", 2, 60, 2),
        "readinessProbe": probe("/readyz", 5, 2, 2),
        "livenessProbe": probe("/healthz", 10, 3, 5),
        "lifecycle": {"preStop": {"exec": {"command": ["sleep", str(PRESTOP_PAUSE_S)]}}},
        "securityContext": {"allowPrivilegeEscalation": False, "readOnlyRootFilesystem": True,
                            "capabilities": {"drop": ["ALL"]}},
        "volumeMounts": [{"name": "tmp", "mountPath": "/tmp"}],
    }
    pod = {
        "metadata": {"labels": labels, "annotations": {"prometheus.io/scrape": "true", "prometheus.io/port": str(PORT),
                                                       "prometheus.io/path": "/metrics"}},
        "spec": {
            "containers": [container],
            "terminationGracePeriodSeconds": grace_period_s(solve_timeout_s),
            "securityContext": {"runAsNonRoot": True, "runAsUser": SECURITY_UID, "runAsGroup": SECURITY_UID,
                                "seccompProfile": {"type": "RuntimeDefault"}},
            "automountServiceAccountToken": False,
            # No SERVICE_HOST/PORT variables: a Service named topp-... would put TOPP_ names in the environment.
            "enableServiceLinks": False,
            "volumes": [{"name": "tmp", "emptyDir": {"sizeLimit": "256Mi"}}],
            "topologySpreadConstraints": [{"maxSkew": 1, "topologyKey": "kubernetes.io/hostname",
                                           "whenUnsatisfiable": "ScheduleAnyway",
                                           "labelSelector": {"matchLabels": labels}}],
        },
    }
    deployment = {
        "apiVersion": "apps/v1",
        "kind": "Deployment",
        "metadata": {"name": NAME, "labels": labels},
        "spec": {
            "replicas": replicas,
            "selector": {"matchLabels": labels},
            "strategy": {"type": "RollingUpdate", "rollingUpdate": {"maxSurge": 1, "maxUnavailable": 0}},
            "template": pod,
        },
    }
    service = {
        "apiVersion": "v1",
        "kind": "Service",
        "metadata": {"name": NAME, "labels": labels},
        "spec": {"type": "ClusterIP", "selector": labels,
                 "ports": [{"name": "http", "port": 80, "targetPort": "http", "protocol": "TCP"}]},
    }
    autoscaler = {
        "apiVersion": "autoscaling/v2",
        "kind": "HorizontalPodAutoscaler",
        "metadata": {"name": NAME, "labels": labels},
        "spec": {
            "scaleTargetRef": {"apiVersion": "apps/v1", "kind": "Deployment", "name": NAME},
            "minReplicas": replicas,
            "maxReplicas": 4 * replicas,
            "metrics": [{"type": "Resource", "resource": {
                "name": "cpu", "target": {"type": "Utilization", "averageUtilization": CPU_TARGET_PERCENT}}}],
        },
    }
    disruption_budget = {
        "apiVersion": "policy/v1",
        "kind": "PodDisruptionBudget",
        "metadata": {"name": NAME, "labels": labels},
        "spec": {"maxUnavailable": 1, "selector": {"matchLabels": labels}},
    }
    return [deployment, service, autoscaler, disruption_budget]


def to_yaml(documents: list[dict], comment: str = "") -> str:
    """A YAML stream of ``documents`` (each JSON, a subset of YAML), after ``comment`` lines."""
    head = "".join(f"# {line}\n" for line in comment.splitlines())
    return head + "".join(f"---\n{json.dumps(doc, indent=2)}\n" for doc in documents)
