"""The live link's security against real servers: OPC UA Basic256Sha256 Sign & Encrypt with
certificates and a user and password (asyncua's server), MQTT with a user and password over TLS
(Mosquitto). Certificates are made for the test (self-signed, 127.0.0.1). The password never
appears in a message."""

from __future__ import annotations

import asyncio
import datetime
import ipaddress
import os
import time

import pytest

from live_helpers import free_port, mapping_file
from twin.errors import TwinError
from twin.live.credentials import Credentials, Secret
from twin.live.mapping import load_mapping

PASSWORD = "pw-7f3a-never-shown"


def _cert(folder, name, uri, server_auth):
    """A self-signed RSA certificate (DER) and key (PEM) with ``uri`` and 127.0.0.1 as alternative names."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import rsa
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    key = rsa.generate_private_key(public_exponent=65537, key_size=2048)
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
    now = datetime.datetime.now(datetime.timezone.utc)
    cert = (x509.CertificateBuilder().subject_name(subject).issuer_name(subject).public_key(key.public_key())
            .serial_number(x509.random_serial_number()).not_valid_before(now - datetime.timedelta(days=1))
            .not_valid_after(now + datetime.timedelta(days=30))
            .add_extension(x509.SubjectAlternativeName([x509.UniformResourceIdentifier(uri), x509.DNSName("localhost"),
                                                        x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]), False)
            .add_extension(x509.BasicConstraints(ca=True, path_length=None), True)
            .add_extension(x509.KeyUsage(True, True, True, True, False, True, False, False, False), True)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH if server_auth
                                                  else ExtendedKeyUsageOID.CLIENT_AUTH]), False)
            .sign(key, hashes.SHA256()))
    der, pem, key_pem = folder / f"{name}.der", folder / f"{name}.pem", folder / f"{name}-key.pem"
    der.write_bytes(cert.public_bytes(serialization.Encoding.DER))
    pem.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    key_pem.write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.TraditionalOpenSSL,
                                          serialization.NoEncryption()))
    return der, pem, key_pem


@pytest.fixture(scope="module")
def secure_plant(tmp_path_factory):
    from live_helpers import ServerThread

    folder = tmp_path_factory.mktemp("pki")
    server_der, _, server_key = _cert(folder, "plant", "urn:freeopcua:python:server", True)
    client_der, _, client_key = _cert(folder, "twin", "urn:twin:live:test", False)
    port = free_port()
    served = load_mapping(mapping_file(folder, opcua_port=port, secure=True, name="served.toml"))
    srv = ServerThread(served, certificate=server_der, private_key=server_key, users={"operator": PASSWORD})
    srv.port, srv.folder, srv.client = port, folder, (client_der, client_key)
    yield srv
    srv.stop()


def _secure_mapping(plant, name="twin.toml"):
    der, key = plant.client
    return load_mapping(mapping_file(plant.folder, opcua_port=plant.port, secure=True, name=name, extra={
        '# certificate = "pki/twin-client.der"': f'certificate = "{der}"',
        '# private_key = "pki/twin-client.pem"': f'private_key = "{key}"'}))


@pytest.mark.slow
def test_opcua_sign_and_encrypt_with_certificate_and_password(secure_plant):
    from twin.live.opcua import OpcuaClient, check_security

    m = _secure_mapping(secure_plant)
    creds = Credentials("operator", Secret(PASSWORD), "the environment")
    assert check_security(m, creds, insecure=False) == "Basic256Sha256_SignAndEncrypt"
    client = OpcuaClient(m, asyncio.Queue(), creds, timeout_s=10.0)
    assert asyncio.run(client.check()) == []
    assert client.client.security_policy.URI.endswith("#Basic256Sha256")


@pytest.mark.slow
def test_opcua_a_wrong_password_is_refused_in_one_line_without_it(secure_plant):
    from twin.live.opcua import OpcuaClient

    m = _secure_mapping(secure_plant)
    wrong = "wrong-" + PASSWORD
    with pytest.raises(TwinError) as e:
        asyncio.run(OpcuaClient(m, asyncio.Queue(), Credentials("operator", Secret(wrong), "x"), timeout_s=10.0)
                    .connect())
    text = str(e.value)
    assert "refused" in text and "\n" not in text and PASSWORD not in text and wrong not in text


@pytest.mark.slow
def test_opcua_an_unencrypted_client_finds_no_endpoint(secure_plant):
    from twin.live.opcua import OpcuaClient

    m = load_mapping(mapping_file(secure_plant.folder, opcua_port=secure_plant.port, name="plain.toml"))
    with pytest.raises(TwinError, match="refused|did not answer"):
        asyncio.run(OpcuaClient(m, asyncio.Queue(), Credentials("operator", Secret(PASSWORD), "x"), True,
                                security="none", timeout_s=5.0).check())


@pytest.fixture(scope="module")
def tls_broker(tmp_path_factory):
    from mosquitto_server import NO_BROKER_VAR, Broker

    if os.environ.get(NO_BROKER_VAR) == "1":
        pytest.skip(f"{NO_BROKER_VAR}=1: no Mosquitto broker expected")
    folder = tmp_path_factory.mktemp("tls")
    _, pem, key = _cert(folder, "broker", "urn:twin:test:broker", True)
    b = Broker(users={"operator": PASSWORD}, tls=(pem, key))
    b.ca = pem
    b.folder_ = folder
    yield b
    b.stop()


def _tls_mapping(b, name):
    return load_mapping(mapping_file(b.folder_, mqtt_port=b.tls_port, secure=True, name=name, extra={
        '# ca_file = "pki/ca.pem"': f'ca_file = "{b.ca}"', 'client_id = "twin-live-glue-join"': f'client_id = "{name}"'}))


def test_mqtt_user_password_over_tls_carries_the_events(tls_broker):
    from twin.live.mqtt import MqttClient, MqttPublisher, check_security

    m = _tls_mapping(tls_broker, "tls-ok")
    creds = Credentials("operator", Secret(PASSWORD), "the environment")
    check_security(m, creds, insecure=False)  # TLS and a user: no refusal, no warning

    async def go():
        q = asyncio.Queue()
        sub = MqttClient(m, q, asyncio.get_running_loop(), creds, timeout_s=5.0)
        sub.start()
        pub = MqttPublisher(m, creds=creds)
        pub.publish(1772431200.0, "buffer_level", 3)
        ev = await asyncio.wait_for(q.get(), 5)
        pub.close()
        sub.stop()
        return ev

    ev = asyncio.run(go())
    assert ev.signal == "buffer_level" and ev.value == 3 and ev.plant_t == 1772431200.0


def test_mqtt_a_wrong_password_is_refused_in_one_line_without_it(tls_broker):
    from twin.live.mqtt import MqttClient

    m = _tls_mapping(tls_broker, "tls-bad")
    wrong = "wrong-" + PASSWORD
    with pytest.raises(TwinError) as e:
        MqttClient(m, asyncio.Queue(), None, Credentials("operator", Secret(wrong), "x"), timeout_s=5.0).start()
    text = str(e.value)
    assert "refused" in text and "\n" not in text and PASSWORD not in text


def test_mqtt_tls_with_an_untrusted_certificate_is_refused(tls_broker, tmp_path):
    from twin.live.mqtt import MqttClient

    _, other, _ = _cert(tmp_path, "other", "urn:other", True)
    m = load_mapping(mapping_file(tmp_path, mqtt_port=tls_broker.tls_port, secure=True, extra={
        '# ca_file = "pki/ca.pem"': f'ca_file = "{other}"'}))
    t0 = time.monotonic()
    with pytest.raises(TwinError):
        MqttClient(m, asyncio.Queue(), None, Credentials("operator", Secret(PASSWORD), "x"), timeout_s=2.0).start()
    assert time.monotonic() - t0 < 4.0
