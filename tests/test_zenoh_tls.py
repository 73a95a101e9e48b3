"""Certificates of ``fusionnav certs`` and mutual TLS on real Zenoh sessions (loopback): a node
with a certificate of the authority connects; one without a certificate, with a certificate of
another authority, or over plain TCP does not, and nothing it publishes arrives."""

from __future__ import annotations

import datetime as dt
import json
import shlex
import stat
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml
from cryptography import x509
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from link.config import ZenohSettings, build_config, free_tcp_port, open_session
from service.api.control import zenoh_readiness
from service.cli import build_parser, main
from service.security.certs import CertError, identities, init_ca, issue, parse_san
from service.settings import Settings

from .tlskit import make_pki, wait_until, write_config

ROOT = Path(__file__).resolve().parents[1]


def load(path: Path) -> x509.Certificate:
    return x509.load_pem_x509_certificate(path.read_bytes())


# ----------------------------------------------------------------------------- certificates
def test_issued_certificates_chain_to_the_authority(tmp_path: Path) -> None:
    ca_path = init_ca(tmp_path)
    node = issue(tmp_path, "r1", "robot", sans=["10.0.0.7", "DNS:bot1.example"], days=30)
    ca, cert = load(ca_path), load(node.certificate)
    cert.verify_directly_issued_by(ca)
    assert ca.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == "r1"
    assert cert.subject.get_attributes_for_oid(NameOID.ORGANIZATIONAL_UNIT_NAME)[0].value == "robot"
    sans = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert set(sans.get_values_for_type(x509.DNSName)) == {"localhost", "r1", "bot1.example"}
    assert {str(a) for a in sans.get_values_for_type(x509.IPAddress)} == {"127.0.0.1",
                                                                           "10.0.0.7"}
    usages = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
    assert {ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH} <= set(usages)
    life = cert.not_valid_after_utc - dt.datetime.now(dt.UTC)
    assert dt.timedelta(days=29) < life <= dt.timedelta(days=30)
    for key in (tmp_path / "ca.key", node.private_key):
        assert stat.S_IMODE(key.stat().st_mode) == 0o600
    assert stat.S_IMODE(node.certificate.stat().st_mode) == 0o644


def test_identities_lists_the_nodes_of_this_authority_only(tmp_path: Path) -> None:
    make_pki(tmp_path)
    other = make_pki(tmp_path / "other", [("intruder", "robot")])
    for suffix in (".crt", ".key"):
        (tmp_path / f"intruder{suffix}").write_bytes((other / f"intruder{suffix}").read_bytes())
    (tmp_path / "junk.crt").write_text("not a certificate")
    (tmp_path / "junk.key").write_text("")
    assert [(i.name, i.role) for i in identities(tmp_path)] == [
        ("r1", "robot"), ("r2", "robot"), ("router", "router"), ("svc", "service"),
        ("svc2", "service")]


@pytest.mark.parametrize(("name", "role", "reason"), [
    ("a/b", "robot", "letters, digits"), ("ca", "robot", "authority"),
    ("r1", "admin", "role must be one of")])
def test_issue_rejects_bad_names_and_roles(tmp_path: Path, name: str, role: str,
                                           reason: str) -> None:
    init_ca(tmp_path)
    with pytest.raises(ValueError, match=reason):
        issue(tmp_path, name, role)  # type: ignore[arg-type]


def test_nothing_is_overwritten_without_force(tmp_path: Path) -> None:
    with pytest.raises(CertError, match="no certificate authority"):
        issue(tmp_path, "r1", "robot")
    init_ca(tmp_path)
    first = issue(tmp_path, "r1", "robot").certificate.read_bytes()
    with pytest.raises(CertError, match="--force"):
        issue(tmp_path, "r1", "robot")
    with pytest.raises(CertError, match="--force"):
        init_ca(tmp_path)
    assert issue(tmp_path, "r1", "robot", force=True).certificate.read_bytes() != first


def test_parse_san() -> None:
    assert parse_san("IP:::1") == x509.IPAddress(__import__("ipaddress").ip_address("::1"))
    assert parse_san("router") == x509.DNSName("router")
    assert parse_san("DNS:10.0.0.1") == x509.IPAddress(
        __import__("ipaddress").ip_address("10.0.0.1"))
    for bad in ("IP:router", "has space", ""):
        with pytest.raises(CertError):
            parse_san(bad)


def test_cli_init_issue_and_config(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    d = str(tmp_path / "pki")
    assert main(["certs", "init", d]) == 0
    assert main(["certs", "issue", d, "--name", "router", "--role", "router",
                 "--san", "DNS:router.site"]) == 0
    assert main(["certs", "issue", d, "--name", "r1", "--role", "robot"]) == 0
    assert main(["certs", "issue", d, "--name", "r1", "--role", "robot"]) == 2
    assert "--force" in capsys.readouterr().err
    assert main(["certs", "zenoh-config", d, "--role", "router"]) == 0
    assert main(["certs", "zenoh-config", d, "--role", "robot", "--name", "r1",
                 "--connect", "tls/router.site:7447", "--certs-path", "/certs"]) == 0
    assert main(["certs", "zenoh-config", d, "--role", "service", "--name", "r1"]) == 2
    assert "role robot, not service" in capsys.readouterr().err
    assert main(["certs", "zenoh-config", d, "--role", "robot", "--name", "r1",
                 "--connect", "tcp/router.site:7447", "-o", "-"]) == 2
    assert "not a tls/ endpoint" in capsys.readouterr().err
    router = build_config(ZenohSettings(mode="router", config_file=Path(d) / "router.json5"))
    assert json.loads(router.get_json("listen/endpoints")) == ["tls/localhost:7447"]
    assert json.loads(router.get_json("access_control/enabled")) is True
    robot = build_config(ZenohSettings(config_file=Path(d) / "r1.json5"))
    assert json.loads(robot.get_json("connect/endpoints")) == ["tls/router.site:7447"]
    tls = json.loads(robot.get_json("transport/link/tls"))
    assert tls["connect_certificate"] == "/certs/r1.crt"
    assert tls["root_ca_certificate"] == "/certs/ca.crt" and tls["enable_mtls"] is True
    assert json.loads(robot.get_json("access_control/enabled")) is False  # robots: none


# ----------------------------------------------------------------------------- handshakes
@pytest.fixture(scope="module")
def pki(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_pki(tmp_path_factory.mktemp("pki"))


@pytest.fixture(scope="module")
def router(pki: Path) -> Iterator[str]:
    """A TLS router on a free loopback port; yields its endpoint."""
    port = free_tcp_port()
    endpoint = f"tls/localhost:{port}"
    config = write_config(pki, "router", listen=[endpoint])
    with open_session(ZenohSettings(mode="router", config_file=config)):
        yield endpoint


def intruder_config(directory: Path, endpoint: str, tls: dict) -> Path:
    path = directory / "intruder.json5"
    path.write_text(json.dumps({"connect": {"endpoints": [endpoint]},
                                "transport": {"link": {"tls": tls}}}))
    return path


def attempts(pki: Path, endpoint: str, tmp_path: Path) -> dict[str, ZenohSettings]:
    """Sessions that must not get in: no client certificate, another authority's, plain TCP."""
    other = make_pki(tmp_path / "other", [("r1", "robot")])
    ca = str(pki / "ca.crt")
    foreign = {"root_ca_certificate": ca, "enable_mtls": True,
               "connect_certificate": str(other / "r1.crt"),
               "connect_private_key": str(other / "r1.key")}
    plain = endpoint.replace("tls/", "tcp/").replace("localhost", "127.0.0.1")
    return {
        "no certificate": ZenohSettings(mode="client", config_file=intruder_config(
            tmp_path, endpoint, {"root_ca_certificate": ca})),
        "other authority": ZenohSettings(mode="client", config_file=intruder_config(
            tmp_path / "other", endpoint, foreign)),
        "plain tcp": ZenohSettings(mode="client", connect=plain),
    }


def intrudes(settings: ZenohSettings, what: str) -> bool:
    """Whether a session opened with ``settings`` reaches the router within 1 s (it publishes
    odometry all along); a session that fails to open does not."""
    try:
        intruder = open_session(settings)
    except ValueError as exc:  # ZenohOpenError
        assert "zenoh could not open a client session (connect tls/localhost:" in str(exc) \
            or "(connect tcp/127.0.0.1:" in str(exc)
        return False
    with intruder:
        for _ in range(20):
            intruder.put("fusionnav/robots/r1/odom", what.encode())
            if intruder.info.routers_zid():
                return True
            wait_until(lambda: False, 0.05)
    return False


def test_only_certificates_of_the_authority_get_in(pki: Path, router: str,
                                                   tmp_path: Path) -> None:
    got: list[bytes] = []
    service = write_config(pki, "svc", connect=[router])
    robot = write_config(pki, "r1", connect=[router])
    with open_session(ZenohSettings(mode="client", config_file=service)) as svc, \
            open_session(ZenohSettings(mode="client", config_file=robot)) as r1:
        svc.declare_subscriber("fusionnav/robots/*/odom", lambda s: got.append(
            s.payload.to_bytes()))
        assert wait_until(lambda: (r1.put("fusionnav/robots/r1/odom", b"r1"), got)[1])
        assert r1.info.routers_zid()
        for what, settings in attempts(pki, router, tmp_path).items():
            assert not intrudes(settings, what), what
        r1.put("fusionnav/robots/r1/odom", b"last")
        assert wait_until(lambda: got[-1] == b"last")
    assert set(got) == {b"r1", b"last"}


# ----------------------------------------------------------------------------- compose
def documented_steps(heading: str) -> list[list[str]]:
    """The ``fusionnav certs`` command lines of the first sh block after ``heading`` in
    docs/security.md."""
    text = (ROOT / "docs" / "security.md").read_text()
    block = text[text.index(heading):].split("```sh\n", 1)[1].split("```", 1)[0]
    return [shlex.split(line)[1:] for line in block.splitlines()
            if line.startswith("fusionnav certs ")]


def test_compose_tls_override_uses_what_the_documented_steps_make(tmp_path: Path) -> None:
    certs = tmp_path / "certs"
    for argv in documented_steps("### Compose with TLS"):
        assert argv[2] == "certs"
        assert main([*argv[:2], str(certs), *argv[3:]]) == 0, argv
    base = yaml.safe_load((ROOT / "docker-compose.yml").read_text())["services"]
    tls = yaml.safe_load((ROOT / "docker-compose.tls.yml").read_text())["services"]
    parser = build_parser()
    zenoh_nodes = {name for name, svc in base.items()  # not the database nor the balancer
                   if "command" in svc and parser.parse_args(svc["command"]).command in (
                       "router", "serve", "sim")}
    assert set(tls) == zenoh_nodes

    def on_host(path: str) -> Path:
        assert path.startswith("/certs/"), path
        return certs / path.removeprefix("/certs/")

    files: dict[str, Path] = {}
    for name, svc in tls.items():
        assert any(v.endswith(":/certs:ro") for v in svc["volumes"]), name
        if "command" in svc:
            args = parser.parse_args(svc["command"])
            files[name] = on_host(args.zenoh_config)
            if args.command == "sim":
                assert args.connect is None and args.robot_id in name
                assert base[name]["command"][:3] == svc["command"][:3]
            else:
                assert args.listen == "tls/0.0.0.0:7447"
        else:
            env = {**base[name]["environment"], **svc["environment"]}
            files[name] = on_host(env["FUSIONNAV_ZENOH_CONFIG_FILE"])
            assert env["FUSIONNAV_ZENOH_CONNECT"] == "tls/router:7447"
    for name, path in files.items():
        config = build_config(ZenohSettings(config_file=path))
        tls_files = json.loads(config.get_json("transport/link/tls"))
        for key in ("root_ca_certificate", "connect_certificate", "connect_private_key"):
            assert on_host(tls_files[key]).is_file(), (name, key)
        if name.startswith("robot-"):
            assert json.loads(config.get_json("connect/endpoints")) == ["tls/router:7447"]
    router = load(certs / "router.crt").extensions.get_extension_for_class(
        x509.SubjectAlternativeName).value
    assert "router" in router.get_values_for_type(x509.DNSName)  # what the robots verify


def test_readiness_names_the_config_files_endpoints(pki: Path) -> None:
    config = write_config(pki, "svc", listen=["tls/localhost:7999"], connect=["tls/router:7447"])
    readiness = zenoh_readiness(Settings(zenoh_config_file=config), open=False)
    assert (readiness.listen, readiness.connect) == (["tls/localhost:7999"], ["tls/router:7447"])
    given = Settings(zenoh_config_file=config, zenoh_listen="", zenoh_connect="tls/other:7447")
    readiness = zenoh_readiness(given, open=False)  # empty: the file's; given: replaced
    assert (readiness.listen, readiness.connect) == (["tls/localhost:7999"], ["tls/other:7447"])
