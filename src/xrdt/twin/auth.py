"""Who may do what on the hub: tokens bound to roles, stored as hashes, and the rules of each role.

* A client authenticates with `{"op": "auth", "token": "..."}` as its first message (our form of
  rosbridge's `auth` op), or `?token=...` in the WebSocket URL for clients that cannot send one.
* Tokens live in a file (`xrdt token new --role ROLE --tokens FILE`), which holds only each
  token's SHA-256, its role, its name, an optional headset id and expiry. The file is re-read
  when it changes, so a revoked token stops working at the next connection.
* Roles (`ROLES`): `viewer` subscribes only; `headset` publishes its own `/headset/<id>/*` (and
  `/xrdt/goal` when the hub's `headset_goals` allows); `operator` sends goals, estop, strategy
  choices and topics outside the contract; `robot` publishes `/robot/odom`, `/map` and
  `/scan`; `tracker` publishes `/people/tracked` (the protocol's "any tracker"). Everyone may
  subscribe.
* `local`: what an unauthenticated client gets under `--insecure-local` (loopback only), every
  right, for development.

A plain SHA-256 rather than a slow password hash: tokens are 256 random bits (`secrets`), so
there is nothing to guess and nothing a slow hash would protect.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import secrets
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from xrdt.twin import protocol as proto

Role = Literal["viewer", "headset", "operator", "robot", "tracker"]
ROLES: tuple[str, ...] = ("viewer", "headset", "operator", "robot", "tracker")
LOCAL = "local"  # --insecure-local: every right, loopback only
TOKEN_PREFIX = "xrdt_"  # every token the hub issues begins with it (never with "-")

#: services and the roles that may call them
SERVICE_ROLES: dict[str, frozenset[str]] = {
    "/xrdt/estop": frozenset({"operator", LOCAL}),
    # A what-if costs about a second of CPU: the people who choose strategies ask for one.
    "/xrdt/whatif": frozenset({"operator", "headset", LOCAL}),
    # Only a person who can see the place confirms that a lost person is gone.
    "/xrdt/clear_lost": frozenset({"operator", LOCAL}),
    # rosapi's read-only listings: what any client may see anyway by subscribing
    **{
        f"/rosapi/{name}": frozenset({"viewer", "headset", "operator", "robot", "tracker", LOCAL})
        for name in ("topics", "topic_type", "services", "nodes")
    },
}
#: what the robot publishes: its odometry and its sensing of the world (environment sync)
ROBOT_TOPICS = ("/robot/odom", "/map", "/scan")
#: topics the operator's choices arrive on
OPERATOR_TOPICS = ("/xrdt/goal", "/xrdt/strategy")


class AuthError(ValueError):
    """A token the hub refuses: unknown, expired, or a malformed auth op. close: the
    connection is closed even if it had a role (a second auth op)."""

    def __init__(self, message: str, close: bool = False) -> None:
        super().__init__(message)
        self.close = close


class TokenEntry(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1, max_length=64)
    role: Role
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$", description="hex SHA-256 of the token")
    headset_id: str | None = Field(
        None, description="headset tokens: the only id this token may publish as"
    )
    created: float = Field(description="unix time, s")
    expires: float | None = Field(None, description="unix time, s (None: never)")


class TokenFile(BaseModel):
    model_config = ConfigDict(extra="forbid")

    tokens: list[TokenEntry] = Field(default_factory=list)


def digest(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


_DURATION = re.compile(r"^\s*(\d+(?:\.\d+)?)\s*([smhd])\s*$")


def parse_duration(text: str) -> float:
    """'90s', '30m', '12h', '7d' → seconds; ValueError naming the form otherwise."""
    m = _DURATION.match(text)
    if not m:
        raise ValueError(f"duration {text!r}: expected a number and s, m, h or d (e.g. 12h, 7d)")
    return float(m.group(1)) * {"s": 1, "m": 60, "h": 3600, "d": 86400}[m.group(2)]


def read_tokens(path: str | Path) -> TokenFile:
    path = Path(path)
    if not path.exists():
        return TokenFile()
    try:
        return TokenFile.model_validate_json(path.read_text() or "{}")
    except ValidationError as exc:
        e = exc.errors()[0]
        loc = ".".join(str(p) for p in e["loc"]) or "file"
        raise ValueError(f"token file {path}: {loc}: {e['msg']}") from None


def new_token(
    path: str | Path,
    role: str,
    name: str | None = None,
    headset_id: str | None = None,
    expires_in: float | None = None,
) -> str:
    """Create a token for `role`, store its hash in `path` (created 0600), return the token."""
    if role not in ROLES:
        raise ValueError(f"unknown role {role!r}; one of {', '.join(ROLES)}")
    if headset_id is not None:
        if role != "headset":
            raise ValueError("--headset-id binds headset tokens only")
        if proto.headset_id(f"/headset/{headset_id}/pose") != headset_id:
            raise ValueError(f"headset id {headset_id!r}: 1-64 of A-Z a-z 0-9 _")
    if expires_in is not None and not expires_in > 0:
        raise ValueError(f"expiry must be a positive duration, got {expires_in} s")
    path = Path(path)
    f = read_tokens(path)
    name = name or f"{role}-{len(f.tokens) + 1}"
    if any(t.name == name for t in f.tokens):
        raise ValueError(f"token file {path} already has a token named {name!r}")
    # A fixed prefix: a bare token_urlsafe starts with "-" one time in 64, and a command line
    # (argparse's `--token TOKEN`) then reads it as an option (a CI failure once).
    token = TOKEN_PREFIX + secrets.token_urlsafe(32)
    now = time.time()
    f.tokens.append(
        TokenEntry(
            name=name,
            role=role,
            sha256=digest(token),
            headset_id=headset_id,
            created=now,
            expires=None if expires_in is None else now + expires_in,
        )
    )
    _write(path, f)
    return token


def revoke_token(path: str | Path, name: str) -> None:
    f = read_tokens(path)
    kept = [t for t in f.tokens if t.name != name]
    if len(kept) == len(f.tokens):
        raise ValueError(f"token file {path} has no token named {name!r}")
    _write(Path(path), TokenFile(tokens=kept))


def _write(path: str | Path, f: TokenFile) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as out:
        out.write(json.dumps(f.model_dump(), indent=2) + "\n")
    os.replace(tmp, path)  # a reader never sees half a file


@dataclass(frozen=True)
class Identity:
    """An authenticated client: its role, the token's name, the headset id it is bound to."""

    role: str
    name: str
    headset_id: str | None = None
    expires: float | None = None

    def expired(self, now: float) -> bool:
        return self.expires is not None and now >= self.expires


class TokenStore:
    """The tokens of a file, re-read when the file changes."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise ValueError(
                f"token file {self.path} not found; create one with "
                f"`xrdt token new --role operator --tokens {self.path}`"
            )
        self._stamp: tuple[float, int] | None = None
        self._by_hash: dict[str, TokenEntry] = {}
        self._load()

    def _load(self) -> None:
        st = self.path.stat()
        stamp = (st.st_mtime, st.st_size)
        if stamp != self._stamp:
            self._by_hash = {t.sha256: t for t in read_tokens(self.path).tokens}
            self._stamp = stamp

    def __len__(self) -> int:
        return len(self._by_hash)

    def identify(self, token: object, now: float) -> Identity:
        if not isinstance(token, str) or not token:
            raise AuthError("auth: token must be a non-empty string")
        try:
            self._load()
        except (OSError, ValueError) as exc:  # keep the tokens we had; say why
            raise AuthError(f"auth: token file unreadable ({exc}); try again") from None
        entry = self._by_hash.get(digest(token))
        if entry is None:
            raise AuthError("auth: unknown token")
        if entry.expires is not None and now >= entry.expires:
            when = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(entry.expires))
            raise AuthError(f"auth: token {entry.name!r} expired at {when}")
        return Identity(entry.role, entry.name, entry.headset_id, entry.expires)


# ---- the rules of each role ------------------------------------------------------------------


def may_publish(
    ident: Identity, topic: str, claimed: str | None, headset_goals: bool
) -> str | None:
    """None if `ident` may advertise/publish `topic`, else the reason. `claimed`: the headset id
    this connection already publishes as (a headset token without a bound id claims the first)."""
    role = ident.role
    if role == LOCAL:
        return None
    known = proto.topic_type(topic)
    hid = proto.headset_id(topic)
    if hid is not None and known is not None:
        if role != "headset":
            return f"role {role} may not publish headset streams ({topic})"
        own = ident.headset_id or claimed
        if own is not None and hid != own:
            return f"headset {own} may not publish as headset {hid} ({topic})"
        return None
    if topic in ROBOT_TOPICS:
        return None if role == "robot" else f"role {role} may not publish {topic}"
    if topic == "/people/tracked":
        return None if role == "tracker" else f"role {role} may not publish /people/tracked"
    if topic in OPERATOR_TOPICS:
        # headset_goals: the wearer commands too (a goal from the controller, a strategy from
        # the what-if list).
        if role == "operator" or (role == "headset" and headset_goals):
            return None
        return f"role {role} may not publish {topic}"
    if known is None:  # a topic outside the contract
        return None if role == "operator" else f"role {role} may not publish {topic}"
    return f"role {role} may not publish {topic}"


def may_call(ident: Identity, service: str) -> str | None:
    allowed = SERVICE_ROLES.get(service)
    if allowed is None or ident.role in allowed:
        return None  # unknown services are answered as such by the hub
    return f"role {ident.role} may not call {service}"
