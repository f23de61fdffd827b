"""Credentials for the live link: from a file or the environment, never printed.

A credentials file is TOML with ``user`` and ``password`` (keep it readable by its owner only);
without one, ``TWIN_LIVE_USER`` and ``TWIN_LIVE_PASSWORD`` are read. The password is held as a
:class:`Secret`, whose ``str`` and ``repr`` are ``***``: no message, log or report can show it.
"""

from __future__ import annotations

import os
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

from twin.errors import TwinError

__all__ = ["Secret", "Credentials", "load_credentials", "USER_VAR", "PASSWORD_VAR", "warn_insecure"]

USER_VAR = "TWIN_LIVE_USER"
PASSWORD_VAR = "TWIN_LIVE_PASSWORD"


class Secret:
    """A password: ``reveal()`` gives it to the link's library, and nothing else shows it."""

    __slots__ = ("_v",)

    def __init__(self, value: str) -> None:
        self._v = value

    def reveal(self) -> str:
        return self._v

    def __repr__(self) -> str:
        return "Secret('***')"

    def __str__(self) -> str:
        return "***"

    def __reduce__(self):  # never pickled into a file or another process
        raise TypeError("a Secret is not pickled")


@dataclass(frozen=True)
class Credentials:
    user: str
    password: Secret
    source: str
    """Where they came from (the file's path or "the environment"), for messages."""


def load_credentials(path: str | Path | None, env: dict | None = None) -> Credentials | None:
    """The credentials of file ``path``, else of the environment ``env`` (default ``os.environ``);
    None when neither gives a user."""
    env = os.environ if env is None else env
    if path is not None:
        p = Path(path)
        try:
            data = tomllib.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise TwinError(f"--credentials {p}: no such file") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise TwinError(f"--credentials {p}: cannot be read ({type(exc).__name__})") from None
        except tomllib.TOMLDecodeError:
            raise TwinError(f"--credentials {p}: is not TOML with user = \"...\" and password = \"...\"") from None
        user, pw = data.get("user"), data.get("password")
        if not isinstance(user, str) or not user or not isinstance(pw, str):
            raise TwinError(f"--credentials {p}: needs user = \"...\" and password = \"...\" (strings)")
        if os.name == "posix" and p.stat().st_mode & 0o077:
            print(f"twin: warning: --credentials {p} is readable by others; chmod 600 it", file=sys.stderr)
        return Credentials(user, Secret(pw), str(p))
    user = env.get(USER_VAR)
    if not user:
        return None
    pw = env.get(PASSWORD_VAR)
    if pw is None:
        raise TwinError(f"{USER_VAR} is set but {PASSWORD_VAR} is not")
    return Credentials(user, Secret(pw), "the environment")


def warn_insecure(what: str) -> None:
    """The one-line warning that ``--insecure`` lets ``what`` through."""
    print(f"twin: warning: --insecure: {what}; use this on a test bench only", file=sys.stderr)
