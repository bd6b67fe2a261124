"""Studios and API keys.

A key is ``cl_<prefix>_<secret>``: the prefix finds the row, the secret is stored only as an
HMAC-SHA256 under the server's secret key (keys are 192-bit random, so a slow password hash buys
nothing and would cost every request). Keys are shown once, at creation.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from dataclasses import dataclass
from datetime import timedelta

from sqlalchemy.orm import Session

from app.db import utcnow
from app.errors import Conflict, Forbidden, InvalidRequest, NotFound, Unauthorized
from app.models import ApiKey, Studio
from app.repositories import studios as repo
from app.repositories.scope import Scope

ROLES = ("member", "admin")
#: A key's ``last_used_at`` is written at most this often (not on every request).
KEY_USE_RESOLUTION = timedelta(minutes=1)


@dataclass(frozen=True)
class Principal:
    """Who is calling: a key of a studio, with a role."""

    key_id: str
    studio_id: str
    role: str

    @property
    def is_admin(self) -> bool:
        return self.role == "admin"

    @property
    def scope(self) -> Scope:
        return Scope(studio_id=self.studio_id, all_studios=self.is_admin)

    @property
    def own_scope(self) -> Scope:
        """The caller's own studio only (for creating things, even as an admin)."""
        return Scope(studio_id=self.studio_id)


@dataclass(frozen=True)
class IssuedKey:
    key: ApiKey
    secret: str  # the full key string, shown once


def _hash(secret: str, pepper: str) -> str:
    return hmac.new(pepper.encode(), secret.encode(), hashlib.sha256).hexdigest()


def issue_key(session: Session, *, studio_id: str, role: str, name: str, pepper: str) -> IssuedKey:
    if role not in ROLES:
        raise InvalidRequest(f"role must be one of {', '.join(ROLES)}, not {role!r}")
    prefix = secrets.token_hex(6)
    secret = secrets.token_urlsafe(24)
    key = repo.add_key(
        session, studio_id=studio_id, name=name, role=role, prefix=prefix,
        secret_hash=_hash(secret, pepper),
    )
    return IssuedKey(key=key, secret=f"cl_{prefix}_{secret}")


def authenticate(session: Session, token: str | None, *, pepper: str) -> Principal:
    """The principal for a presented key; :class:`Unauthorized` for anything else."""
    if not token:
        raise Unauthorized("an API key is required: send 'Authorization: Bearer <key>'")
    parts = token.split("_", 2)
    if len(parts) != 3 or parts[0] != "cl":
        raise Unauthorized("malformed API key")
    key = repo.key_by_prefix(session, parts[1])
    if key is None or not hmac.compare_digest(key.secret_hash, _hash(parts[2], pepper)):
        raise Unauthorized("unknown API key")
    if key.revoked_at is not None:
        raise Unauthorized("this API key has been revoked")
    repo.record_key_use(session, key, utcnow(), KEY_USE_RESOLUTION)
    return Principal(key_id=key.id, studio_id=key.studio_id, role=key.role)


def create_studio(session: Session, principal: Principal, name: str) -> Studio:
    if not principal.is_admin:
        raise Forbidden("only admins create studios")
    if repo.get_studio_by_name(session, name) is not None:
        raise Conflict(f"a studio named {name!r} already exists")
    return repo.add_studio(session, name)


def get_studio(session: Session, principal: Principal, studio_id: str) -> Studio:
    studio = repo.get_studio(session, principal.scope, studio_id)
    if studio is None:
        raise NotFound(f"no studio {studio_id!r}")
    return studio


def list_studios(session: Session, principal: Principal) -> list[Studio]:
    return repo.list_studios(session, principal.scope)


def create_key(
    session: Session, principal: Principal, *, studio_id: str, role: str, name: str, pepper: str
) -> IssuedKey:
    get_studio(session, principal, studio_id)  # 404 for another studio
    if role == "admin" and not principal.is_admin:
        raise Forbidden("only admins create admin keys")
    return issue_key(session, studio_id=studio_id, role=role, name=name, pepper=pepper)


def list_keys(session: Session, principal: Principal) -> list[ApiKey]:
    return repo.list_keys(session, principal.scope)


def revoke_key(session: Session, principal: Principal, key_id: str) -> ApiKey:
    """Revoke a key of the caller's studio (any studio for an admin); never the caller's own.

    A key revoking itself is refused (409): the studio's last key would lock the studio out, and
    a script that loops over ``GET /v1/keys`` would cut its own branch. To retire a leaked key,
    create another (``POST /v1/studios/{id}/keys``) and revoke the old one with it.
    """
    key = repo.get_key(session, principal.scope, key_id)
    if key is None:
        raise NotFound(f"no API key {key_id!r}")
    if key.id == principal.key_id:
        raise Conflict({"message": "a key cannot revoke itself: create another key of the "
                        "studio and revoke this one with it", "field": "key_id",
                        "value": key_id})
    if key.revoked_at is None:
        key.revoked_at = utcnow()
    return key


def bootstrap_admin(session: Session, *, studio_name: str, pepper: str) -> IssuedKey:
    """The first admin key (CLI): creates the operators' studio if needed."""
    studio = repo.get_studio_by_name(session, studio_name) or repo.add_studio(session, studio_name)
    return issue_key(session, studio_id=studio.id, role="admin", name="bootstrap", pepper=pepper)
