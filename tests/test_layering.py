from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path


def test_core_imports_without_web_or_redis() -> None:
    """core is the domain: importing all of it must pull in neither Dash nor Redis nor RQ, and do no work."""
    code = (
        "import importlib, pkgutil, sys, core\n"
        "for m in pkgutil.walk_packages(core.__path__, 'core.'): importlib.import_module(m.name)\n"
        "bad = [m for m in ('dash', 'redis', 'rq', 'flask', 'plotly') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_a_worker_evaluates_calls_without_importing_what_only_other_jobs_need(tmp_path: Path) -> None:
    """A worker's start is part of every run's time: ``bluelight worker`` and a default run's job import neither
    scipy.stats (0.4 s) nor the experiments and controls, which only their own jobs import."""
    code = (
        "import sys\n"
        "import bluelight.cli, workers.worker\n"
        "from workers import jobs\n"
        "fingerprint = jobs.serve()\n"
        "ids = jobs._warm().ds.incidents['incident_id'].astype(str).tolist()[:300]\n"
        "done = jobs.evaluate_calls('t', fingerprint, ids, estimator='corrected', neighbourhood='london')\n"
        "assert done['read'] == 'whole', done\n"
        "heavy = ('scipy.stats', 'core.study.experiments', 'core.study.negative_control')\n"
        "print([m for m in heavy if m in sys.modules])\n"
    )
    env = {**os.environ, "BLUELIGHT_STAMPS": str(tmp_path / "stamps")}
    out = subprocess.run(
        [sys.executable, "-c", code], check=True, timeout=120, capture_output=True, text=True, env=env
    )
    assert out.stdout.strip() == "[]"


LAYERS = ("base", "records", "routing", "io", "dispatch", "simulation", "study", "closed_loop", "live")
"""``core``'s subpackages, lowest first: a module may import its own layer and the layers before it, never one
after it (the base is ``core``'s top-level modules: errors, coords, clock, bundled, arrays)."""


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 2 or (len(parts) == 2 and parts[1] in LAYERS) else "base"


def _core_imports(path: Path) -> list[tuple[int, str]]:
    """Every ``core`` module a file imports, wherever the import stands (a function's lazy import counts too)."""
    import ast

    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        found += [(node.lineno, n) for n in names if n == "core" or n.startswith("core.")]
    return found


def test_core_subpackages_import_one_way() -> None:
    """base <- records <- routing <- io <- dispatch <- simulation <- study <- closed_loop <- live."""
    root = Path(__file__).parents[1]
    modules = sorted((root / "core").rglob("*.py"))
    assert len(modules) > 50, "the walk found too few modules: the pattern is stale"
    breaks = []
    for path in modules:
        here = ".".join(path.relative_to(root).with_suffix("").parts).removesuffix(".__init__")
        for line, target in _core_imports(path):
            if target != "core" and LAYERS.index(_layer(target)) > LAYERS.index(_layer(here)):
                breaks.append(f"{here}:{line} imports {target}")
    assert not breaks, breaks


def test_the_layer_rule_catches_an_upward_import(tmp_path: Path) -> None:
    """The check above is not vacuous: routing importing the study is caught, and a sibling import is not."""
    bad = tmp_path / "m.py"
    bad.write_text("from core.study.idle import IdleFleet\nfrom core.routing.network import Snapped\n")
    layers = [_layer(t) for _, t in _core_imports(bad)]
    assert layers == ["study", "routing"]
    assert LAYERS.index("study") > LAYERS.index(_layer("core.routing.engine"))
    assert _layer("core.errors") == "base" and _layer("core.clock") == "base"


def test_core_stays_small_enough_to_read() -> None:
    """No module of ``core`` passes 800 lines, and at most 8 modules stand at its top level (the style guide)."""
    root = Path(__file__).parents[1] / "core"
    long = {
        str(p.relative_to(root)): n
        for p in root.rglob("*.py")
        if (n := len(p.read_text().splitlines())) > 800
    }
    assert not long, long
    top = sorted(p.name for p in root.glob("*.py"))
    assert len(top) <= 8, top


def test_the_dashboard_talks_to_workers_through_the_queue_only() -> None:
    """The web app enqueues jobs and reads results; it never loads the workers' job code (or their warm state)."""
    code = "import sys, dashboard.app\nassert 'workers.jobs' not in sys.modules\n"
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_the_docs_document_every_column() -> None:
    """The data-set format page's tables stay true to the schema."""
    from core.records.incidents import OPTIONAL_TABLES, TABLES

    readme = (Path(__file__).parents[1] / "docs" / "data" / "datasets.md").read_text()
    for table, columns in {**TABLES, **OPTIONAL_TABLES}.items():
        assert f"`{table}`" in readme
        for col in columns:
            name = (
                "lat"
                if col.name == "location"
                else (f"{col.name}_lat" if col.kind == "location" else col.name)
            )
            assert f"`{name}`" in readme, (table, col.name)


def test_every_error_core_raises_is_a_bluelight_error() -> None:
    """Walk core's modules: each ``raise X(...)`` names a class derived from BluelightError, so the CLI and the
    callbacks, which catch that root, turn every one of them into a message rather than a traceback."""
    import ast
    import importlib
    import pkgutil

    import core
    from core.errors import BluelightError

    offenders = []
    for info in pkgutil.walk_packages(core.__path__, "core."):
        module = importlib.import_module(info.name)
        source = module.__file__
        assert source is not None
        tree = ast.parse(Path(source).read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Raise) and isinstance(node.exc, ast.Call):
                func = node.exc.func
                name = func.id if isinstance(func, ast.Name) else getattr(func, "attr", "?")
                raised = getattr(module, name, None)
                if not (isinstance(raised, type) and issubclass(raised, BluelightError)):
                    offenders.append(f"{info.name}:{node.lineno} raises {name}")
    assert not offenders, offenders


def test_the_component_ids_the_browser_script_names_exist() -> None:
    """``assets/bluelight.js`` matches triggers and sources by id: a renamed id in ``dashboard/ids.py`` would
    silently stop the replay clock, so every quoted ``replay-…``/``train-…``/``exp-…`` id there must exist."""
    import re

    from dashboard import ids

    script = (Path(__file__).parents[1] / "assets" / "bluelight.js").read_text()
    named = set(re.findall(r"[\"']((?:replay|train|exp)-[a-z-]+)[\"']", script))
    known = {v for k, v in vars(ids).items() if k.isupper() and isinstance(v, str)}
    assert named, "the script names no component id: the pattern above is stale"
    assert named <= known, sorted(named - known)
