"""The tool's side of LTI 1.3 registration, kept in the data directory::

    DATA_DIR/lti/tool-key.pem      the tool's RSA private key (PEM, file mode 0600), made on first use
    DATA_DIR/lti/platforms.json    the platforms it trusts (``grader lti add-platform``)

A platform is an issuer (the LMS's URL, Moodle's "Platform ID") with the client id it gave this
tool, the deployment ids it may launch from, and its three endpoints: the OIDC authentication
request URL, the OAuth2 token URL and the JWKS URL of its public keys. :class:`ToolConf` is
pylti1p3's tool configuration over that file; several client ids per issuer are allowed.
"""

from __future__ import annotations

import json
import os
import secrets
import threading
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from pylti1p3.deployment import Deployment
from pylti1p3.registration import Registration
from pylti1p3.tool_config import ToolConfAbstract

from grader.fileio import atomic_write

KEY_FILE = "tool-key.pem"
PLATFORMS_FILE = "platforms.json"
_key_lock = threading.Lock()


@dataclass
class Platform:
    issuer: str  # the LMS's issuer ("Platform ID" in Moodle: its wwwroot)
    client_id: str  # the id the LMS gave this tool ("Client ID")
    auth_url: str  # OIDC authentication request URL (Moodle: /mod/lti/auth.php)
    token_url: str  # OAuth2 access token URL (Moodle: /mod/lti/token.php)
    jwks_url: str  # the LMS's public keys (Moodle: /mod/lti/certs.php)
    deployment_ids: list[str] = field(default_factory=list)
    audience: str = ""  # the token endpoint's audience where it is not token_url (rare)

    def registration(self, private_pem: str, public_pem: str) -> Registration:
        reg = (Registration().set_issuer(self.issuer).set_client_id(self.client_id).set_auth_login_url(self.auth_url)
               .set_auth_token_url(self.token_url).set_key_set_url(self.jwks_url)
               .set_tool_private_key(private_pem).set_tool_public_key(public_pem))
        if self.audience:
            reg.set_auth_audience(self.audience)
        return reg


def lti_dir(data_dir: str | os.PathLike) -> Path:
    return Path(data_dir) / "lti"


def tool_keys(data_dir: str | os.PathLike) -> tuple[str, str]:
    """The tool's (private, public) key pair as PEM text, generated on first use: a 2048-bit RSA
    key written with mode 0600 (created under a temporary name and linked into place, so two
    processes starting at once agree on one key). A key file that others may read is narrowed
    to 0600."""
    from cryptography.hazmat.primitives import serialization

    folder = lti_dir(data_dir)
    path = folder / KEY_FILE
    with _key_lock:
        if not path.exists():
            from cryptography.hazmat.primitives.asymmetric import rsa

            folder.mkdir(parents=True, exist_ok=True)
            key = rsa.generate_private_key(public_exponent=65537, key_size=2048)
            pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                    serialization.NoEncryption())
            tmp = folder / f".{KEY_FILE}.{secrets.token_hex(4)}"
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            try:
                with os.fdopen(fd, "wb") as fh:
                    fh.write(pem)
                    fh.flush()
                    os.fsync(fh.fileno())
                try:
                    os.link(tmp, path)  # fails if another process made one first: theirs is used
                except FileExistsError:
                    pass
            finally:
                tmp.unlink(missing_ok=True)
        if path.stat().st_mode & 0o077:
            os.chmod(path, 0o600)
        private_pem = path.read_text()
    key = serialization.load_pem_private_key(private_pem.encode(), password=None)
    public_pem = key.public_key().public_bytes(serialization.Encoding.PEM,
                                               serialization.PublicFormat.SubjectPublicKeyInfo).decode()
    return private_pem, public_pem


def public_jwk(public_pem: str) -> dict[str, Any]:
    """The tool's public key as a JWK (kid: its RFC 7638 thumbprint, alg RS256, use sig)."""
    return dict(Registration.get_jwk(public_pem))


def load_platforms(data_dir: str | os.PathLike) -> list[Platform]:
    path = lti_dir(data_dir) / PLATFORMS_FILE
    if not path.is_file():
        return []
    return [Platform(**p) for p in json.loads(path.read_text()).get("platforms", [])]


def add_platform(data_dir: str | os.PathLike, platform: Platform) -> tuple[Platform, bool]:
    """Register ``platform``, or update the one with the same issuer and client id (its URLs are
    replaced, its deployment ids added to). Returns the stored platform and whether it is new."""
    platforms = load_platforms(data_dir)
    for i, old in enumerate(platforms):
        if (old.issuer, old.client_id) == (platform.issuer, platform.client_id):
            ids = old.deployment_ids + [d for d in platform.deployment_ids if d not in old.deployment_ids]
            platforms[i] = platform = Platform(**{**asdict(platform), "deployment_ids": ids})
            created = False
            break
    else:
        platforms.append(platform)
        created = True
    folder = lti_dir(data_dir)
    folder.mkdir(parents=True, exist_ok=True)
    atomic_write(folder / PLATFORMS_FILE,
                 json.dumps({"platforms": [asdict(p) for p in platforms]}, indent=2).encode() + b"\n", durable=True)
    return platform, created


class ToolConf(ToolConfAbstract):
    """pylti1p3's tool configuration over the data directory: the platforms file (read when this
    object is made, so a platform added while the service runs counts from the next request) and
    the tool's key pair."""

    def __init__(self, data_dir: str | os.PathLike, keys: tuple[str, str] | None = None):
        super().__init__()
        self.issuers_relation_types = {}  # the base class's is shared by every instance
        self.platforms = load_platforms(data_dir)
        self.private_pem, self.public_pem = keys or tool_keys(data_dir)

    # every issuer may have several client ids (several registrations of this tool in one LMS)
    def check_iss_has_one_client(self, iss: str) -> bool:
        return False

    def check_iss_has_many_clients(self, iss: str) -> bool:
        return True

    def platform(self, iss: str, client_id: str | None = None) -> Platform | None:
        """The registered platform of ``iss`` with ``client_id``; without a client id, the issuer's
        only one (None when it has several: the LMS must say which)."""
        found = [p for p in self.platforms if p.issuer == iss and (client_id is None or p.client_id == client_id)]
        return found[0] if len(found) == 1 else None

    def knows_issuer(self, iss: str) -> bool:
        return any(p.issuer == iss for p in self.platforms)

    def find_registration_by_issuer(self, iss: str, *args, **kwargs) -> Registration | None:
        return self.find_registration_by_params(iss, None, *args, **kwargs)

    def find_registration_by_params(self, iss: str, client_id: str | None, *args, **kwargs) -> Registration | None:
        p = self.platform(iss, client_id or None)
        return p.registration(self.private_pem, self.public_pem) if p else None

    def find_deployment(self, iss: str, deployment_id: str) -> Deployment | None:
        return self.find_deployment_by_params(iss, deployment_id, None)

    def find_deployment_by_params(self, iss: str, deployment_id: str, client_id: str | None, *args,
                                  **kwargs) -> Deployment | None:
        p = self.platform(iss, client_id)
        if p is None or deployment_id not in p.deployment_ids:
            return None
        return Deployment().set_deployment_id(deployment_id)

    def get_jwks(self, iss: str | None = None, client_id: str | None = None, **kwargs) -> dict[str, Any]:
        """The tool's public keys (one key, the same for every platform)."""
        return {"keys": [public_jwk(self.public_pem)]}
