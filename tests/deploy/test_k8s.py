"""The Kubernetes base (deploy/k8s/base): parses, is complete, and its fields agree with each other."""

from __future__ import annotations

import shutil
import subprocess

import pytest
import yaml

from tests.deploy.contract import K8S, MIGRATE_ARGV, SERVE_ARGV, load_yaml_documents

BASE = K8S / "base"
TEMPLATE = BASE / "secret.template.yaml"


def _all_manifests() -> list[tuple[str, dict]]:
    out = []
    for path in sorted(BASE.glob("*.yaml")):
        if path.name == "kustomization.yaml":
            continue
        out += [(path.name, doc) for doc in load_yaml_documents(path)]
    return out


MANIFESTS = _all_manifests()


def _one(kind: str) -> dict:
    found = [doc for _, doc in MANIFESTS if doc["kind"] == kind]
    assert len(found) == 1, f"expected one {kind}, found {len(found)}"
    return found[0]


@pytest.fixture(scope="module")
def deployment() -> dict:
    return _one("Deployment")


@pytest.fixture(scope="module")
def container(deployment) -> dict:
    containers = deployment["spec"]["template"]["spec"]["containers"]
    assert len(containers) == 1, "one container (one uvicorn process) per pod"
    return containers[0]


@pytest.fixture(scope="module")
def config() -> dict:
    return _one("ConfigMap")["data"]


def _seconds(value: str) -> float:
    return float(value)


# ------------------------------------------------------------------------------------------- structure


@pytest.mark.parametrize("name, doc", MANIFESTS, ids=[f"{n}:{d.get('kind')}" for n, d in MANIFESTS])
def test_manifest_has_identity(name, doc):
    assert isinstance(doc.get("apiVersion"), str) and doc["apiVersion"], name
    assert isinstance(doc.get("kind"), str) and doc["kind"], name
    assert doc.get("metadata", {}).get("name"), name
    assert doc["metadata"].get("labels", {}).get("app.kubernetes.io/name") == "resched", name
    assert "namespace" not in doc["metadata"], f"{name}: the namespace is the overlay's choice"


def test_kustomization_lists_every_manifest_but_the_secret_template():
    kust = load_yaml_documents(BASE / "kustomization.yaml")[0]
    assert kust["kind"] == "Kustomization"
    listed = set(kust["resources"])
    for r in listed:
        assert (BASE / r).is_file(), f"kustomization lists missing {r}"
    on_disk = {p.name for p in BASE.glob("*.yaml")} - {"kustomization.yaml", TEMPLATE.name}
    assert listed == on_disk
    assert TEMPLATE.name not in listed, "the Secret template must not be applied"
    assert not any(doc["kind"] == "Secret" for name, doc in MANIFESTS if name != TEMPLATE.name)
    assert [i["name"] for i in kust.get("images", [])] == ["resched"]


def test_kinds_present():
    kinds = sorted(doc["kind"] for _, doc in MANIFESTS)
    for kind in ("ConfigMap", "Deployment", "HorizontalPodAutoscaler", "Job", "Secret", "Service"):
        assert kind in kinds


# ------------------------------------------------------------------------------------------ deployment


def test_one_uvicorn_process_running_the_readme_command(container):
    assert container["command"] == SERVE_ARGV
    assert "args" not in container
    assert "--workers" not in " ".join(container["command"])


def test_probes(container):
    port = {p["name"]: p["containerPort"] for p in container["ports"]}
    assert port == {"http": 8000}
    paths = {k: container[k]["httpGet"]["path"] for k in ("startupProbe", "readinessProbe", "livenessProbe")}
    assert paths == {"startupProbe": "/healthz", "readinessProbe": "/readyz", "livenessProbe": "/healthz"}
    for k in ("startupProbe", "readinessProbe", "livenessProbe"):
        assert container[k]["httpGet"]["port"] in ("http", 8000)
        assert container[k]["timeoutSeconds"] < container[k]["periodSeconds"]
    startup = container["startupProbe"]
    assert startup["periodSeconds"] * startup["failureThreshold"] >= 120, "room for torch import and connect"


def _quantity(q) -> float:
    """CPU in cores or memory in bytes, from a Kubernetes quantity."""
    s = str(q)
    units = {"m": 1e-3, "Ki": 2**10, "Mi": 2**20, "Gi": 2**30, "Ti": 2**40, "k": 1e3, "M": 1e6, "G": 1e9}
    for u in sorted(units, key=len, reverse=True):
        if s.endswith(u):
            return float(s[: -len(u)]) * units[u]
    return float(s)


def test_resources(container, config):
    res = container["resources"]
    for kind in ("requests", "limits"):
        assert set(res[kind]) >= {"cpu", "memory"}, kind
    for r in ("cpu", "memory"):
        assert _quantity(res["requests"][r]) <= _quantity(res["limits"][r]), r
    # Each control call uses one HiGHS and one torch thread: the limit must cover the concurrency.
    threads = int(config["RESCHED_MAX_CONCURRENCY"]) * max(
        int(config["RESCHED_HIGHS_THREADS"]), int(config["RESCHED_TORCH_THREADS"])
    )
    assert _quantity(res["limits"]["cpu"]) >= threads
    assert _quantity(res["requests"]["memory"]) >= 2**30, "torch and the ensemble need about 1 GiB"


def test_shutdown_grace_covers_prestop_and_drain(deployment, container, config):
    spec = deployment["spec"]["template"]["spec"]
    grace = spec["terminationGracePeriodSeconds"]
    sleep = container["lifecycle"]["preStop"]["exec"]["command"]
    assert sleep[0] == "sleep"
    pre_stop = _seconds(sleep[1])
    graceful = _seconds(config["RESCHED_GRACEFUL_SHUTDOWN_S"])
    assert grace > pre_stop > 0 and graceful > 0
    # SIGTERM comes after preStop, so the drain happens after it: both must fit before SIGKILL.
    assert grace >= pre_stop + graceful + 5
    # The drain must outlast one control call at its budget (an extended answer and its persisting).
    assert graceful > _seconds(config["RESCHED_BUDGET_S"])


def test_thread_environment(container, config):
    env = {e["name"]: e.get("value") for e in container["env"]}
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        assert env[name] == "1", name
    assert config["RESCHED_TORCH_THREADS"] == "1"
    assert config["RESCHED_HIGHS_THREADS"] == "1"
    assert [r["configMapRef"]["name"] for r in container["envFrom"]] == [_one("ConfigMap")["metadata"]["name"]]


def test_secrets_come_from_the_secret(container):
    refs = {e["name"]: e["valueFrom"]["secretKeyRef"] for e in container["env"] if "valueFrom" in e}
    assert set(refs) == {"DATABASE_URL", "RESCHED_API_KEY", "RESCHED_API_KEYS"}
    assert refs["RESCHED_API_KEYS"].get("optional") is True, "keys with roles are optional"
    assert not any(r.get("optional") for n, r in refs.items() if n != "RESCHED_API_KEYS")
    template = load_yaml_documents(TEMPLATE)[0]
    for name, ref in refs.items():
        assert ref["name"] == template["metadata"]["name"]
        assert ref["key"] in template["stringData"], name


def test_secret_template_holds_no_secret():
    template = load_yaml_documents(TEMPLATE)[0]
    assert template["kind"] == "Secret"
    assert "data" not in template, "base64 data would hide real values; the template uses stringData"
    for key, value in template["stringData"].items():
        assert "REPLACE_ME" in value, f"{key} must be a placeholder"


def test_pods_run_unprivileged(deployment, container):
    pod = deployment["spec"]["template"]["spec"]
    assert pod["securityContext"]["runAsNonRoot"] is True
    assert pod["securityContext"]["runAsUser"] != 0
    sc = container["securityContext"]
    assert sc["allowPrivilegeEscalation"] is False
    assert sc["readOnlyRootFilesystem"] is True
    mounts = {m["mountPath"] for m in container["volumeMounts"]}
    assert {"/tmp", "/var/lib/resched"} <= mounts, "writable paths under a read-only root"


def test_rollout_keeps_capacity(deployment):
    ru = deployment["spec"]["strategy"]["rollingUpdate"]
    assert ru["maxUnavailable"] == 0
    ann = deployment["spec"]["template"]["metadata"]["annotations"]
    assert ann["prometheus.io/scrape"] == "true"
    assert ann["prometheus.io/path"] == "/metrics"
    assert ann["prometheus.io/port"] == "8000"


def test_configmap_names_real_settings(config):
    """Every RESCHED_* key is a field of the service's Settings (a typo would be silently ignored)."""
    settings = pytest.importorskip("service.settings", reason="service.settings not importable")
    fields = set(settings.Settings.model_fields)
    for key in config:
        assert key.startswith(settings.ENV_PREFIX), key
        assert key[len(settings.ENV_PREFIX) :].lower() in fields, f"{key} is not a setting"
    assert config["RESCHED_MIGRATE_ON_STARTUP"] == "false", "the Job migrates; replicas must not race it"
    settings.load_settings(**{k[len(settings.ENV_PREFIX) :].lower(): v for k, v in config.items()})


# ------------------------------------------------------------------------------ service, HPA, PDB, job


def test_service_selects_the_pods(deployment):
    svc = _one("Service")
    pod_labels = deployment["spec"]["template"]["metadata"]["labels"]
    assert svc["spec"]["selector"].items() <= pod_labels.items()
    assert deployment["spec"]["selector"]["matchLabels"].items() <= pod_labels.items()
    assert [p["targetPort"] for p in svc["spec"]["ports"]] == ["http"]


def test_hpa(deployment):
    hpa = _one("HorizontalPodAutoscaler")
    assert hpa["apiVersion"] == "autoscaling/v2"
    ref = hpa["spec"]["scaleTargetRef"]
    assert (ref["kind"], ref["name"]) == ("Deployment", deployment["metadata"]["name"])
    assert 2 <= hpa["spec"]["minReplicas"] <= hpa["spec"]["maxReplicas"]
    assert "replicas" not in deployment["spec"], "the HPA owns the replica count; apply would reset it"
    cpu = [m for m in hpa["spec"]["metrics"] if m["type"] == "Resource" and m["resource"]["name"] == "cpu"]
    assert cpu and 0 < cpu[0]["resource"]["target"]["averageUtilization"] <= 100


def test_pdb_selects_the_pods(deployment):
    pdb = _one("PodDisruptionBudget")
    pod_labels = deployment["spec"]["template"]["metadata"]["labels"]
    assert pdb["spec"]["selector"]["matchLabels"].items() <= pod_labels.items()
    assert pdb["spec"]["minAvailable"] < _one("HorizontalPodAutoscaler")["spec"]["minReplicas"]


def test_migration_job(container):
    job = _one("Job")
    spec = job["spec"]["template"]["spec"]
    (c,) = spec["containers"]
    assert c["command"] == MIGRATE_ARGV
    assert c["image"] == container["image"], "the Job migrates to the schema of the image being rolled out"
    assert spec["restartPolicy"] == "Never"
    assert 0 < job["spec"]["backoffLimit"] <= 5
    assert job["spec"]["activeDeadlineSeconds"] > 0
    assert job["metadata"]["labels"]["app.kubernetes.io/component"] == "migrate"
    assert job["metadata"]["annotations"]["argocd.argoproj.io/hook"] == "PreSync"
    env = {e["name"]: e["valueFrom"]["secretKeyRef"]["key"] for e in c["env"]}
    assert env == {"DATABASE_URL": "DATABASE_URL"}
    # The pod labels differ from the Deployment's selector, so the Service never routes to it.
    assert (
        job["spec"]["template"]["metadata"]["labels"]["app.kubernetes.io/component"]
        != _one("Deployment")["spec"]["selector"]["matchLabels"]["app.kubernetes.io/component"]
    )


def test_rollout_script_parses():
    if shutil.which("bash") is None:
        pytest.skip("bash missing")
    subprocess.run(["bash", "-n", str(K8S / "rollout.sh")], check=True)


# ------------------------------------------------------------------------------------- external tools


def test_kustomize_build():
    kubectl = shutil.which("kubectl")
    if kubectl is None:
        pytest.skip("kubectl not installed: `kubectl kustomize` not checked")
    out = subprocess.run([kubectl, "kustomize", str(BASE)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    docs = [d for d in yaml.safe_load_all(out.stdout) if d]
    kinds = sorted(d["kind"] for d in docs)
    assert kinds == sorted(d["kind"] for n, d in MANIFESTS if n != TEMPLATE.name)
    images = {
        c["image"]
        for d in docs
        if d["kind"] in ("Deployment", "Job")
        for c in d["spec"]["template"]["spec"]["containers"]
    }
    assert images == {"resched:0.1.0"}
    assert all(d["metadata"]["labels"]["app.kubernetes.io/part-of"] == "resched" for d in docs)


def test_schemas():
    """Strict validation against the Kubernetes OpenAPI schemas (optional: pip install kubernetes-validate)."""
    kv = pytest.importorskip("kubernetes_validate", reason="kubernetes-validate not installed: schemas not checked")
    for _name, doc in MANIFESTS:
        kv.validate(doc, "1.30.0", strict=True)
