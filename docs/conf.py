"""Sphinx configuration for Bluelight's docs; they build offline, and nothing is fetched.

Markdown pages (MyST), the API from the docstrings (numpydoc), the CLI reference from the click commands
(sphinx-click).

Two parts are generated at build time, never typed: the API pages (one per ``core`` subpackage and per other
package, listing every module there is, so a new or moved module cannot be missed) and the performance table (from
the benchmarks' JSON in ``bench/results/``).
"""

from __future__ import annotations

import importlib
import json
import pkgutil
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
GENERATED = Path(__file__).parent / "_generated"

project = "Bluelight"
author = "the Bluelight team"
copyright = "2026, the Bluelight team (code: MIT; bundled data: ODbL 1.0 and OGL v3)"
extensions = ["myst_parser", "sphinx.ext.autodoc", "numpydoc", "sphinx_click"]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build"]
html_theme = "furo"
html_title = "Bluelight"
html_static_path: list[str] = []
myst_heading_anchors = 3
myst_enable_extensions = ["colon_fence"]

autodoc_default_options = {"members": True, "member-order": "bysource", "ignore-module-all": True}
"""Every public member with a docstring, not only those in ``__all__``: a constant a docstring cites is documented."""
autodoc_typehints = "signature"
autodoc_preserve_defaults = True
numpydoc_show_class_members = False
numpydoc_validation_checks: set[str] = set()
numpydoc_xref_param_type = False

nitpicky = True
nitpick_ignore_regex = [
    # other projects' types: offline, there is no inventory of theirs to resolve them against
    (
        r"py:.*",
        r"(numpy|np|npt|pandas|pd|scipy|networkx|redis|rq|dash|dash_leaflet|flask|flask_limiter|flask_login|werkzeug|"
        r"click|jsonschema|"
        r"routingkit_cch|rk|pyproj|plotly|go|pa|pyarrow|fakeredis|selenium)\..*",
    ),
    (
        r"py:.*",
        r"(datetime|pathlib|collections|collections\.abc|typing|zoneinfo|threading|enum|subprocess|io|"
        r"concurrent\.futures|multiprocessing|logging|json|hashlib|types|contextlib|dataclasses|abc|re|socket)\..*",
    ),
    (
        r"py:class",
        r"(Path|datetime|date|timedelta|Any|Callable|Iterator|Iterable|Sequence|Mapping|Collection|"
        r"Generator|Hashable|TypeVar|Protocol|Self|Literal|ClassVar|NamedTuple|IntEnum|Enum|ZoneInfo|Lock|Event|"
        r"Redis|Queue|Job|Worker|Dash|Flask|Response|Blueprint|Context|Parameter|Pipeline|Transformer|Timestamp|"
        r"DataFrame|Series|DatetimeIndex|Index|NDArray|ndarray|dtype|Generator|Figure|Popen|Thread|TextIO|"
        r"Component|Process|BaseException|_ScalarT|_Metres|F|T|K|V)",
    ),
    (r"py:class", r"(FloatArray|IntArray|BoolArray|CCH)"),
    (r"py:class", r"(list|dict|tuple|set|type)\[.*"),  # a generic in an annotation, split at its comma
    # private names are not in the docs (a docstring may still point a reader at one)
    (r"py:.*", r"(.*\.)?_[A-Za-z]\w*"),
    (r"py:class", r".*\.(F|T)"),  # TypeVars
    (r"py:mod", r"(ast|importlib|inspect|pkgutil)"),
    (
        r"py:.*",
        r"(int|float|str|bool|bytes|object|type|tuple|list|dict|set|frozenset|None|Ellipsis|"
        r"NotImplemented|\.\.\.)",
    ),
]

PACKAGES = ("core", "workers", "dashboard", "bluelight")
"""Bluelight's own packages: every other name in a signature is another project's."""
CORE_ORDER = ["base", "records", "routing", "io", "dispatch", "simulation", "study", "closed_loop", "live"]


def _modules(package: str) -> list[str]:
    pkg = importlib.import_module(package)
    found = pkgutil.walk_packages(pkg.__path__, f"{package}.")
    return sorted(m.name for m in found if not m.name.endswith(".__main__"))  # running it is its only job


def _api_pages() -> None:
    """One page per ``core`` layer and per other package, every module of it on the page."""
    out = GENERATED / "api"
    out.mkdir(parents=True, exist_ok=True)
    pages: list[tuple[str, str, list[str]]] = []
    core = _modules("core")
    base = [m for m in core if m.count(".") == 1 and m.split(".")[1] not in CORE_ORDER]
    pages.append(("core-base", "core: base modules", ["core", *base]))
    for layer in CORE_ORDER[1:]:
        prefix = f"core.{layer}"
        pages.append(
            (f"core-{layer}", prefix, [m for m in core if m == prefix or m.startswith(prefix + ".")])
        )
    for package in PACKAGES[1:]:
        pages.append((package, package, [package, *_modules(package)]))
    names = []
    for (
        slug,
        title,
        modules,
    ) in pages:  # reStructuredText: the docstrings are, and MyST would read them as Markdown
        body = [title, "=" * len(title), ""]
        for module in modules:
            body += [f"``{module}``", "-" * (len(module) + 4), "", f".. automodule:: {module}", ""]
        (out / f"{slug}.rst").write_text("\n".join(body))
        names.append(f"_generated/api/{slug}")
    index = [
        "# API reference",
        "",
        "Generated from the docstrings: one page per layer of `core`, then the other",
        "packages.",
        "",
        "```{toctree}",
        ":maxdepth: 1",
        "",
        *[f"/{n}" for n in names],
        "```",
        "",
    ]
    (GENERATED / "api.md").write_text("\n".join(index))


def _fmt(value: object, unit: str) -> str:
    if isinstance(value, float):
        return f"{value:,.3f} {unit}" if value < 10 else f"{value:,.1f} {unit}"
    return f"{value} {unit}".strip()


def _performance_table() -> None:
    """The benchmarks' latest results against their targets, from ``bench/results/*.json``."""
    rows = [
        "| benchmark | measure | measured | target | met | n | when, commit |",
        "|---|---|---|---|---|---|---|",
    ]
    files = sorted((ROOT / "bench" / "results").glob("*.json"))
    for path in files:
        doc = json.loads(path.read_text())
        when = f"{doc['when']}, {doc['commit']}" + (
            f", probe {doc['probe_s']:.2f} s" if doc.get("probe_s") else ""
        )
        for r in doc["rows"]:
            met = {True: "met", False: "**missed**", None: ""}[r.get("met")]
            rows.append(
                f"| `{doc['benchmark']}` | {r['what']} | {_fmt(r['measured'], r['unit'])} | "
                f"{r.get('target') or ''} | {met} | {r.get('n', '')} | {when} |"
            )
    text = "\n".join(rows) if files else "No benchmark has written a result yet."
    (GENERATED / "performance_table.md").write_text(text + "\n")


def _glossary() -> None:
    """The words the pages use, from the one table the pages' tooltips read (``dashboard/glossary.py``)."""
    from dashboard.glossary import TERMS

    rows = ["| term | meaning |", "|---|---|", *(f"| {t} | {m} |" for t, m in TERMS.items())]
    (GENERATED / "glossary_table.md").write_text("\n".join(rows) + "\n")


def _skip_foreign(app: object, what: str, name: str, obj: object, skip: bool, options: object) -> bool | None:
    """Skip what a module imported from another project (scipy's ``cKDTree``, say): it is theirs to document."""
    import types

    home = getattr(obj, "__module__", None) or ""
    if isinstance(obj, type) and not home.startswith(PACKAGES):
        return True
    if isinstance(obj, types.GenericAlias) and obj.__origin__ in (dict, list, tuple):
        return True  # an alias such as dict[str, Any], which autodoc cannot sign
    return None


def setup(app: Any) -> None:
    """Generate the API pages and the performance table before the build reads the sources."""
    app.connect("autodoc-skip-member", _skip_foreign)
    GENERATED.mkdir(exist_ok=True)
    _api_pages()
    _performance_table()
    _glossary()
