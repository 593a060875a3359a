"""TLS for the hub: a server context from PEM files, or a self-signed certificate made with
`cryptography` so that WebXR pages load from a headset on the LAN (browsers give WebXR to
https:// pages only, off localhost)."""

from __future__ import annotations

import datetime
import ipaddress
import socket
import ssl
from pathlib import Path


def server_context(cert: str | Path | None, key: str | Path | None) -> ssl.SSLContext:
    if not cert or not key:
        raise ValueError("TLS needs both a certificate and its key (--tls-cert and --tls-key)")
    for what, p in (("certificate", cert), ("key", key)):
        if not Path(p).is_file():
            raise ValueError(f"TLS {what} file not found: {p}")
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
    ctx.minimum_version = ssl.TLSVersion.TLSv1_2
    try:
        ctx.load_cert_chain(str(cert), str(key))
    except ssl.SSLError as exc:
        raise ValueError(f"TLS: cannot load {cert} with {key}: {exc.reason or exc}") from None
    return ctx


def client_context(cafile: str | Path | None = None) -> ssl.SSLContext:
    """A client context trusting `cafile` (e.g. the hub's self-signed certificate) or the
    system's roots."""
    ctx = ssl.create_default_context(cafile=str(cafile) if cafile else None)
    return ctx


def local_addresses() -> list[str]:
    """This machine's addresses a headset on the LAN may use (best effort, no traffic sent)."""
    out = {"127.0.0.1", "::1"}
    try:
        for info in socket.getaddrinfo(socket.gethostname(), None):
            out.add(str(info[4][0]))
    except OSError:
        pass
    return sorted(out)


def self_signed(
    folder: str | Path, hosts: list[str] | None = None, days: int = 365
) -> tuple[Path, Path]:
    """Write `hub.crt` and `hub.key` (0600) in `folder` for `hosts` (names and IPs; default:
    localhost, this host's name and addresses) and return their paths. An existing pair that
    covers the hosts and has not expired is kept, so headsets that trusted it keep trusting it."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    crt, key_path = folder / "hub.crt", folder / "hub.key"
    hosts = sorted(set(hosts or ["localhost", socket.gethostname(), *local_addresses()]))
    names: list[x509.GeneralName] = []
    for h in hosts:
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            names.append(x509.DNSName(h))
    now = datetime.datetime.now(datetime.UTC)
    if crt.is_file() and key_path.is_file():
        old = x509.load_pem_x509_certificate(crt.read_bytes())
        try:
            have = set(old.extensions.get_extension_for_class(x509.SubjectAlternativeName).value)
        except x509.ExtensionNotFound:
            have = set()
        if set(names) <= have and old.not_valid_after_utc > now + datetime.timedelta(days=1):
            return crt, key_path
    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "xrdt hub")])
    cert = (
        x509.CertificateBuilder()
        .subject_name(subject)
        .issuer_name(subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=days))
        .add_extension(x509.SubjectAlternativeName(names), critical=False)
        .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
        .sign(key, hashes.SHA256())
    )
    import os

    fd = os.open(key_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(
            key.private_bytes(
                serialization.Encoding.PEM,
                serialization.PrivateFormat.PKCS8,
                serialization.NoEncryption(),
            )
        )
    crt.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    return crt, key_path
