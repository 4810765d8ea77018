"""CLI commands, one module each (see heliflight.cli)."""
from __future__ import annotations


def signing_key_flag(path: str | None) -> bytes | None:
    """The secret of ``--signing-key FILE`` (None without the flag); a bad file is one UserError line."""
    if path is None:
        return None
    from heliflight.bridge.signing import SigningKeyError, read_key_file
    from heliflight.cli import UserError

    try:
        return read_key_file(path)
    except SigningKeyError as exc:
        raise UserError(f"--signing-key: {exc}") from None
