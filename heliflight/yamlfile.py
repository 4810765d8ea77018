"""Reading a user's YAML file: one clear line for every way it can be wrong, never a traceback."""
from __future__ import annotations

from pathlib import Path

import yaml

MAX_DEPTH = 64  # nesting levels; far beyond any profile or mission, far below the recursion limit


class YamlFileError(ValueError):
    """The file cannot be read as YAML (message names the file and what is wrong)."""


def _depth_ok(text: str) -> bool:
    """Nesting of block and flow collections, from the event stream (no recursion)."""
    depth = 0
    for event in yaml.parse(text, Loader=yaml.SafeLoader):
        if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            depth += 1
            if depth > MAX_DEPTH:
                return False
        elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
            depth -= 1
    return True


def load_yaml(path: str | Path, what: str):
    """Parse ``path`` (UTF-8 YAML); ``what`` names the file's role in the messages ('profile')."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise YamlFileError(f"{p}: cannot read {what}: {exc.strerror or exc}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise YamlFileError(f"{p}: {what} is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start})") from None
    try:
        if not _depth_ok(text):
            raise YamlFileError(f"{p}: {what} nests deeper than {MAX_DEPTH} levels")
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise YamlFileError(f"{p}: not valid YAML{where} ({what}): {problem}") from None
    except RecursionError:
        raise YamlFileError(f"{p}: {what} nests too deeply") from None
