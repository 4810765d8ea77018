"""docs/api.md's example runs as written (its first Python block)."""
from __future__ import annotations

import re
from pathlib import Path

DOC = Path(__file__).resolve().parent.parent / "docs" / "api.md"


def test_the_api_example_flies(capsys):
    code = re.search(r"```python\n(.*?)```", DOC.read_text(), re.S).group(1)
    exec(compile(code, str(DOC), "exec"), {"__name__": "api_example"})
    out = capsys.readouterr().out
    assert out.startswith("complete Cause.COMPLETE LAND True") and "max position error" in out
