"""deploy/ agrees with what it deploys: the compose file and the Kubernetes
StatefulSet run the image `make image` builds, with the Dockerfile's user,
port and state directory, and the compose file's nginx reaches every
replica by the name deploy/nginx/skyhold.conf gives it; both routers hash
on the header the client sends. (The manifests' schemas are `make deploy-check`'s.)"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from skyhold.routing import ROUTE_HEADER
from skyhold.server import find_repo_root

REPO = find_repo_root()
assert REPO is not None, "the deploy tests run inside the skyhold repository"
DEPLOY = REPO / "deploy"


def dockerfile_env() -> dict[str, str]:
    text = (REPO / "Dockerfile").read_text()
    return dict(re.findall(r"(SKYHOLD_[A-Z_]+)=(\S+)", text))


def dockerfile_user() -> str:
    users = re.findall(r"(?m)^USER\s+(\S+)$", (REPO / "Dockerfile").read_text())
    assert len(set(users)) == 1, users
    return users[0]


def made_image() -> str:
    """The image `make image` builds (the Makefile's IMAGE)."""
    match = re.search(r"(?m)^IMAGE \?= (\S+)$", (REPO / "Makefile").read_text())
    assert match, "the Makefile names no IMAGE"
    return match[1]


def nginx_conf() -> str:
    return (DEPLOY / "nginx" / "skyhold.conf").read_text()


def load(path: Path) -> list[Any]:
    return [doc for doc in yaml.safe_load_all(path.read_text()) if doc]


def test_compose_runs_three_replicas_of_the_made_image_on_its_redis_behind_the_nginx_config() -> None:
    (compose,) = load(DEPLOY / "compose.yaml")
    services = compose["services"]
    replicas = sorted(name for name in services if name.startswith("skyhold-"))
    assert replicas == ["skyhold-0", "skyhold-1", "skyhold-2"]
    assert set(services) == {*replicas, "redis", "nginx"}
    port = dockerfile_env()["SKYHOLD_ADDR"].rsplit(":", 1)[1]
    for name in replicas:
        service = services[name]
        assert service["image"] == made_image(), name
        assert service["user"] == dockerfile_user(), name
        assert service["read_only"] is True, name
        assert service["environment"]["SKYHOLD_REPLICA_NAME"] == name
        # Every replica on the compose file's Redis, none on a volume of its own.
        assert service["environment"]["SKYHOLD_STATE_URL"] == "redis://redis:6379/0", name
        assert "volumes" not in service, name
    assert "--appendonly" in services["redis"]["command"]
    # nginx reaches each replica by its service name, on the image's port.
    upstreams = re.findall(r"(?m)^\s*server\s+(\S+):(\d+)", nginx_conf())
    assert upstreams == [(name, port) for name in replicas]
    nginx = services["nginx"]
    (listen,) = re.findall(r"(?m)^\s*listen\s+(\d+)\s+http2;", nginx_conf())
    assert nginx["ports"] == [f"127.0.0.1:{listen}:{listen}"]
    assert nginx["volumes"] == ["./nginx/skyhold.conf:/etc/nginx/conf.d/default.conf:ro"]


def test_the_routers_hash_on_the_header_the_client_sends() -> None:
    variable = "$http_" + ROUTE_HEADER.replace("-", "_")
    assert f"hash {variable} consistent;" in nginx_conf()
    ingress = next(doc for doc in load(DEPLOY / "kubernetes" / "ingress.yaml") if doc["kind"] == "Ingress")
    annotations = ingress["metadata"]["annotations"]
    assert annotations["nginx.ingress.kubernetes.io/upstream-hash-by"] == variable
    assert annotations["nginx.ingress.kubernetes.io/backend-protocol"] == "GRPC"


def test_the_statefulset_runs_the_made_image_with_grpc_probes_on_the_manifests_redis() -> None:
    (sts,) = load(DEPLOY / "kubernetes" / "statefulset.yaml")
    spec = sts["spec"]
    (container,) = spec["template"]["spec"]["containers"]
    assert container["image"] == made_image()
    user, group = dockerfile_user().split(":")
    security = spec["template"]["spec"]["securityContext"]
    assert (str(security["runAsUser"]), str(security["runAsGroup"])) == (user, group)
    port = int(dockerfile_env()["SKYHOLD_ADDR"].rsplit(":", 1)[1])
    for probe in ("readinessProbe", "livenessProbe", "startupProbe"):
        assert container[probe]["grpc"]["port"] == port, probe
    services = {doc["metadata"]["name"]: doc for doc in load(DEPLOY / "kubernetes" / "services.yaml")}
    assert services[spec["serviceName"]]["spec"]["clusterIP"] == "None"
    # The state URL names the Redis Service of redis.yaml, on its port.
    env = {e["name"]: e.get("value") for e in container["env"]}
    redis_docs = {doc["kind"]: doc for doc in load(DEPLOY / "kubernetes" / "redis.yaml")}
    redis_service = redis_docs["Service"]
    (redis_port,) = redis_service["spec"]["ports"]
    assert env["SKYHOLD_STATE_URL"] == f"redis://{redis_service['metadata']['name']}:{redis_port['port']}/0"
