"""Static checks of the deployment files: the compose file, the Dockerfile's settings and commands,
the shipped map and the deployment docs agree with the code. Building and running the image is
``make docker-check`` (scripts/docker-check.sh)."""

from __future__ import annotations

import re
import shlex
import subprocess
import tomllib
from pathlib import Path

import numpy as np
import pytest
import yaml

from service.cli import build_parser
from service.core import load_map
from service.core.scenes import make_scene
from service.settings import Settings

ROOT = Path(__file__).resolve().parents[1]
IMAGE_MAPS = "/opt/fusionnav/maps/"
ENV_NAME = re.compile(r"\bFUSIONNAV_[A-Z0-9_]+")


@pytest.fixture(scope="module")
def compose() -> dict:
    return yaml.safe_load((ROOT / "docker-compose.yml").read_text())


@pytest.fixture(scope="module")
def dockerfile() -> str:
    return (ROOT / "Dockerfile").read_text()


def dockerfile_env(text: str) -> dict[str, str]:
    """The ``FUSIONNAV_*`` values of the Dockerfile's ENV instructions."""
    joined = text.replace("\\\n", " ")
    env: dict[str, str] = {}
    for line in joined.splitlines():
        if line.startswith("ENV "):
            for item in shlex.split(line[4:]):
                key, _, value = item.partition("=")
                if key.startswith("FUSIONNAV_"):
                    env[key] = value
    return env


def instruction(text: str, name: str) -> list[str]:
    return [line.split(None, 1)[1] for line in text.replace("\\\n", " ").splitlines()
            if line.startswith(name + " ")]


def fusionnav_services(compose: dict) -> dict[str, dict]:
    """The services that run the fusionnav image (the others: the database, the balancer)."""
    return {name: svc for name, svc in compose["services"].items()
            if svc["image"] == "fusionnav:latest"}


def settings_names() -> set[str]:
    return {f"FUSIONNAV_{name.upper()}" for name in Settings.model_fields}


def test_compose_has_router_service_and_simulated_robots(compose: dict) -> None:
    services = fusionnav_services(compose)
    assert {"router", "service"} <= set(services)
    robots = [s for s in services.values() if s["command"][0] == "sim"]
    assert len(robots) >= 1
    for svc in compose["services"].values():
        assert svc["build"]["context"] == "."


def test_compose_commands_parse_with_the_real_cli(compose: dict) -> None:
    parser = build_parser()
    for name, svc in fusionnav_services(compose).items():
        args = parser.parse_args(svc["command"])
        assert args.command in {"router", "serve", "sim"}, name


def test_compose_service_is_a_zenoh_client_of_the_router(compose: dict,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    services = compose["services"]
    router = build_parser().parse_args(services["router"]["command"])
    port = router.listen.rsplit(":", 1)[1]
    env = services["service"]["environment"]
    for key, value in env.items():
        monkeypatch.setenv(key, str(value))
    settings = Settings()
    assert settings.zenoh_mode == "client"
    assert settings.zenoh_connect == f"tcp/router:{port}"
    assert settings.zenoh_listen == ""
    published = {p.split(":")[-1] for p in services["router"]["ports"]}
    assert port in published


def test_compose_robots_connect_to_the_router_and_use_a_shipped_map(compose: dict) -> None:
    services = compose["services"]
    port = build_parser().parse_args(services["router"]["command"]).listen.rsplit(":", 1)[1]
    sims = [build_parser().parse_args(s["command"]) for s in fusionnav_services(compose).values()
            if s["command"][0] == "sim"]
    assert len({a.robot_id for a in sims}) == len(sims), "robot ids must differ"
    for args in sims:
        assert args.connect == f"tcp/router:{port}"
        path = str(args.map)
        assert path.startswith(IMAGE_MAPS)
        grid = load_map(ROOT / "maps" / path.removeprefix(IMAGE_MAPS))
        cx, cy = grid.world_to_cell(args.start[0], args.start[1])
        assert grid.data[cy, cx] == 0, f"{args.robot_id} starts on an obstacle"


def test_compose_store_is_a_named_volume_on_data(compose: dict, dockerfile: str) -> None:
    volumes = compose["services"]["service"]["volumes"]
    named = [v.split(":")[0] for v in volumes if v.split(":")[1] == "/data"]
    assert named and named[0] in compose["volumes"]
    assert dockerfile_env(dockerfile)["FUSIONNAV_DATA_DIR"] == "/data"
    assert '"/data"' in instruction(dockerfile, "VOLUME")[0]


def test_every_fusionnav_variable_used_is_a_setting(compose: dict, dockerfile: str) -> None:
    used = set(ENV_NAME.findall(dockerfile))
    for svc in compose["services"].values():
        used |= {k for k in svc.get("environment", {}) if k.startswith("FUSIONNAV_")}
    used |= set(ENV_NAME.findall((ROOT / "scripts" / "docker-check.sh").read_text()))
    unknown = used - settings_names()
    assert not unknown, f"not settings of service/settings.py: {sorted(unknown)}"


def test_image_env_values_are_valid_settings(dockerfile: str,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    env = dockerfile_env(dockerfile)
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    settings = Settings()
    assert settings.host == "0.0.0.0"
    assert settings.port == 8080
    assert settings.zenoh_listen.endswith(":7447")
    exposed = instruction(dockerfile, "EXPOSE")[0].split()
    assert {str(settings.port), "7447"} <= set(exposed)


def test_dockerfile_shape(dockerfile: str) -> None:
    assert "ARG BASE_IMAGE=python:3.12-slim" in dockerfile
    assert len(instruction(dockerfile, "FROM")) >= 2, "multi-stage"
    user = instruction(dockerfile, "USER")[-1]
    assert user.split(":")[0] not in {"0", "root"}
    health = instruction(dockerfile, "HEALTHCHECK")[0]
    assert "/healthz" in health and "FUSIONNAV_PORT" in health
    assert instruction(dockerfile, "ENTRYPOINT") == ['["fusionnav-entrypoint"]']
    assert instruction(dockerfile, "CMD")[-1] == '["serve"]'
    # the kernels are warmed into /opt/numba-cache and used from a copy on /tmp (read-only root)
    assert "NUMBA_CACHE_DIR=/tmp/numba-cache" in dockerfile
    assert "NUMBA_CACHE_DIR=/opt/numba-cache python -m service.warmup" in dockerfile
    entrypoint = (ROOT / "scripts" / "docker-entrypoint.sh").read_text()
    assert "/opt/numba-cache/." in entrypoint and 'exec fusionnav "$@"' in entrypoint
    # the deps layer, strictly from the lock, comes before the code is copied
    lines = dockerfile.splitlines()
    deps = next(i for i, ln in enumerate(lines)
                if "pip install --require-hashes --no-deps -r requirements.lock" in ln)
    code = next(i for i, ln in enumerate(lines) if ln.startswith("COPY . "))
    assert deps < code
    assert "pip check" in dockerfile


def test_compose_service_reads_its_tokens_from_a_secret(compose: dict) -> None:
    """It listens on all interfaces: without a token file it would refuse to start."""
    service = compose["services"]["service"]
    assert service["secrets"] == ["fusionnav_tokens"]
    assert service["environment"]["FUSIONNAV_API_TOKENS_FILE"] == "/run/secrets/fusionnav_tokens"
    assert compose["secrets"]["fusionnav_tokens"]["file"].endswith("tokens.txt}")


def test_compose_runs_every_container_hardened(compose: dict) -> None:
    for name, svc in compose["services"].items():
        assert svc["read_only"] is True, name
        assert svc["cap_drop"] == ["ALL"], name
        assert "/tmp" in svc["tmpfs"], name
        assert "no-new-privileges:true" in svc["security_opt"], name


def test_dockerignore_lets_in_the_packages_and_maps() -> None:
    allowed = {ln[1:].rstrip("/") for ln in (ROOT / ".dockerignore").read_text().splitlines()
               if ln.startswith("!")}
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    packages = project["tool"]["hatch"]["build"]["targets"]["wheel"]["packages"]
    assert set(packages) | {"pyproject.toml", "requirements.lock", "README.md", "maps",
                            "scripts/docker-entrypoint.sh"} <= allowed


def test_shipped_map_is_paper_scene_2() -> None:
    """When the generator changes, regenerate the files: ``python -c "from service.core.scenes
    import make_scene; from service.core.mapfiles import save_map;
    save_map(make_scene(2).grid, 'maps/scene2.yaml')"``."""
    scene = make_scene(2)
    grid = load_map(ROOT / "maps" / "scene2.yaml")
    assert grid.resolution == scene.grid.resolution
    assert grid.origin == scene.grid.origin
    np.testing.assert_array_equal(grid.data, scene.grid.data)


def test_docs_list_every_setting() -> None:
    docs = (ROOT / "docs" / "deployment.md").read_text()
    rows = set(re.findall(r"^\| `(FUSIONNAV_[A-Z0-9_]+)` \|", docs, flags=re.M))
    assert rows == settings_names()


def test_docker_scripts_are_valid_shell() -> None:
    subprocess.run(["bash", "-n", str(ROOT / "scripts" / "docker-check.sh")], check=True)
    subprocess.run(["sh", "-n", str(ROOT / "scripts" / "docker-entrypoint.sh")], check=True)
    subprocess.run(["bash", "-n", str(ROOT / ".ci" / "run")], check=True)


def test_compose_replicas_share_one_postgres_store_behind_the_balancer(
        compose: dict, monkeypatch: pytest.MonkeyPatch) -> None:
    services = compose["services"]
    replicas = {name: svc for name, svc in fusionnav_services(compose).items()
                if svc["command"][0] == "serve"}
    assert len(replicas) >= 2
    ids = set()
    for svc in replicas.values():
        for key, value in svc["environment"].items():
            monkeypatch.setenv(key, str(value))
        settings = Settings()
        assert settings.store == "postgres"
        assert settings.database_url is not None and "@db:5432/" in settings.database_url
        ids.add(settings.replica_id)
        assert "ports" not in svc  # only the balancer publishes HTTP
        assert "db" in svc["depends_on"]
    assert len(ids) == len(replicas)
    for name in ("db", "lb"):
        assert services[name]["build"]["dockerfile"] == "docker/infra.Dockerfile"
        assert services[name]["build"]["target"] in ("postgres", "haproxy")
    haproxy = (ROOT / "docker" / "haproxy.cfg").read_text()
    servers = set(re.findall(r"^\s*server \S+ (\S+):8080", haproxy, flags=re.M))
    assert servers == set(replicas)
    assert services["lb"]["ports"] == ["${HTTP_PUBLISH:-8080}:8080"]
    stages = re.findall(r"^FROM \S+ AS (\S+)", (ROOT / "docker" / "infra.Dockerfile").read_text(),
                        flags=re.M)
    assert {"postgres", "haproxy"} <= set(stages)

