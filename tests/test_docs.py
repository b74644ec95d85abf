"""The docs and the README name only code and files that exist (the Sphinx build checks its own references)."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

ROOT = Path(__file__).parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
PAGES = [p for p in PAGES if "_build" not in p.parts and "_generated" not in p.parts]
DOTTED = re.compile(r"`((?:core|workers|dashboard|bluelight)(?:\.\w+)+)(?:\(\))?`")
LINK = re.compile(r"\]\(([^)#:]+\.(?:md|png|py))\)")


def _resolves(name: str) -> bool:
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:k]))
        except ImportError:
            continue
        try:
            for attr in parts[k:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return False
        return True
    return False


def test_every_module_function_or_class_the_pages_name_exists() -> None:
    named = {(page.name, m) for page in PAGES for m in DOTTED.findall(page.read_text())}
    assert len(named) > 10, "the pattern found too little: it is stale"
    missing = sorted(f"{page}: {name}" for page, name in named if not _resolves(name))
    assert not missing, missing


def test_every_file_the_pages_link_to_exists() -> None:
    broken = [
        f"{page.relative_to(ROOT)}: {target}"
        for page in PAGES
        for target in LINK.findall(page.read_text())
        if not (page.parent / target).exists()
    ]
    assert not broken, broken


def test_the_readme_stays_a_front_door() -> None:
    """At most 150 lines, the two set-up commands, the SYNTHETIC warning, the attributions."""
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 150
    assert "bluelight serve" in text and "bash .ci/run" in text
    assert "SYNTHETIC" in text and "ODbL" in text and "Open Government Licence" in text


def test_a_stale_name_would_be_caught() -> None:
    assert _resolves("core.study.evaluation.CallEvaluator")
    assert not _resolves("core.evaluation.CallEvaluator") and not _resolves("core.study.evaluation.Nothing")
