"""No rig.yaml value is restated as a literal in the packages' modules, configs or launch
files: a copy would silently shadow the configuration (CONVENTIONS.md, Parameters).

Precise enough not to flag every 0, 1 or 0.5: only the distinctive numbers of rig.yaml
are looked for, those with at least three significant digits (1245.0, 314.16, 62.8,
0.0302, ...), as Python number tokens and as YAML/launch scalars.  A block that lists a
sweep of the paper's values on purpose is fenced by `# rig-literals: begin. <reason>` and
`# rig-literals: end`.  The packages' tests are not scanned: they hold the paper's tables
and data sheets as independent checks of rig.yaml."""

from __future__ import annotations

import io
import re
import tokenize
from decimal import Decimal
from pathlib import Path
from typing import Any

import yaml

REPO = Path(__file__).resolve().parents[1]
RIG_YAML = REPO / "exo4_description" / "config" / "rig.yaml"
PACKAGES = ("exo4_description", "exo4_control", "exo4_drivers", "exo4_sim")
_YAML_NUMBER = re.compile(r"(?<![\w.])-?\d+\.?\d*(?:[eE][+-]?\d+)?(?![\w.])")
_FENCE = re.compile(r"#\s*rig-literals:\s*(begin|end)\b(.*)")


def _leaves(node: Any, path: str, out: dict[float, str]) -> None:
    if isinstance(node, dict):
        for key, value in node.items():
            _leaves(value, f"{path}.{key}" if path else str(key), out)
    elif isinstance(node, list):
        for i, value in enumerate(node):
            _leaves(value, f"{path}[{i}]", out)
    elif isinstance(node, int | float | str) and not isinstance(node, bool):
        try:
            x = float(node)
        except ValueError:
            return
        out.setdefault(abs(x), path)


def distinctive_rig_values() -> dict[float, str]:
    """{|value|: its rig.yaml path} for the values with >= 3 significant digits."""
    found: dict[float, str] = {}
    _leaves(yaml.safe_load(RIG_YAML.read_text(encoding="utf-8")), "", found)
    return {x: p for x, p in found.items()
            if x != 0 and len(Decimal(repr(x)).normalize().as_tuple().digits) >= 3}


def _scanned_files() -> list[Path]:
    files: list[Path] = []
    for pkg in PACKAGES:
        files += sorted((REPO / pkg / pkg).rglob("*.py"))
        files += sorted(p for p in (REPO / pkg / "config").glob("*.yaml") if p != RIG_YAML)
        files += sorted((REPO / pkg / "launch").glob("*.py"))
    return files


def _numbers(path: Path) -> list[tuple[int, str]]:
    text = path.read_text(encoding="utf-8")
    fenced: set[int] = set()
    start = None
    for n, line in enumerate(text.splitlines(), 1):
        m = _FENCE.search(line)
        if m and m.group(1) == "begin":
            assert m.group(2).strip(" .:"), f"{path}:{n}: a rig-literals fence needs a reason"
            start = n
        elif m and start is not None:
            fenced.update(range(start, n + 1))
            start = None
    if path.suffix == ".py":
        tokens = tokenize.generate_tokens(io.StringIO(text).readline)
        found = [(t.start[0], t.string) for t in tokens if t.type == tokenize.NUMBER]
    else:
        found = []
        for n, line in enumerate(text.splitlines(), 1):
            code = line.split("#", 1)[0]
            found += [(n, m.group(0)) for m in _YAML_NUMBER.finditer(code)]
    return [(n, s) for n, s in found if n not in fenced]


def test_the_rig_has_distinctive_values_to_look_for() -> None:
    """The check has something to find: the reference stiffness and the drive data."""
    values = distinctive_rig_values()
    assert 1245.0 in values and 0.0302 in values and 62.8 in values
    assert 1.0 not in values and 0.5 not in values and 40.0 not in values


def test_no_rig_value_is_restated_as_a_literal() -> None:
    values = distinctive_rig_values()
    hits = []
    for path in _scanned_files():
        for line, token in _numbers(path):
            try:
                x = abs(float(token.replace("_", "")))
            except ValueError:
                continue
            if x in values:
                hits.append(f"{path.relative_to(REPO)}:{line}: {token} restates rig.yaml "
                            f"{values[x]}")
    assert not hits, ("take these from rig.yaml (exo4_description.params: a declaration's "
                      "rig=, rig_default, rig_field):\n" + "\n".join(hits))


def test_the_scan_finds_a_restated_value(tmp_path: Path) -> None:
    """A literal 1245.0 in code and in a YAML file is found; a fenced one is not."""
    code = tmp_path / "m.py"
    code.write_text("K = 1245.0\n# rig-literals: begin. the paper's sweep\nS = (1245.0,)\n"
                    "# rig-literals: end\n", encoding="utf-8")
    conf = tmp_path / "c.yaml"
    conf.write_text("a:\n  k: 1245.0   # 314.16 in a comment is fine\n", encoding="utf-8")
    assert [s for _, s in _numbers(code)] == ["1245.0"]
    assert [s for _, s in _numbers(conf)] == ["1245.0"]
