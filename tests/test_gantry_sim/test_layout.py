"""The package layout as the README describes it: layered imports with no cycles, one module
that imports rerun, the controllers free of the simulator."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LAYERS = (
    "rig",
    "identification",
    "design",
    "config",
    "output",
    "paper",
    "runs",
    "sweep",
    "bench",
    "cli",
)


def _imports(path: Path) -> set[str]:
    """Absolute names of every module ``path`` imports, at any depth of the file."""
    package = ".".join(path.relative_to(ROOT).with_suffix("").parts)
    if path.name == "__init__.py":
        package += ".__init__"
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: -node.level]
                name = ".".join([*base, node.module] if node.module else base)
            else:
                name = node.module
            out.add(name)
            out |= {f"{name}.{a.name}" for a in node.names}
    return out


def _layer(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "gantry_sim" or len(parts) < 2:
        return None
    return parts[1] if parts[1] in LAYERS else None


def test_gantry_sim_imports_only_its_own_layer_and_those_below():
    bad = []
    for path in (ROOT / "gantry_sim").rglob("*.py"):
        here = _layer(".".join(path.relative_to(ROOT).with_suffix("").parts))
        if here is None:
            continue  # gantry_sim/__init__.py and __main__.py: lazy re-exports, the entry point
        for name in _imports(path):
            there = _layer(name)
            if there is not None and LAYERS.index(there) > LAYERS.index(here):
                bad.append(f"{path.relative_to(ROOT)} ({here}) imports {name} ({there})")
    assert not bad, "\n".join(sorted(bad))


def test_controllers_never_import_the_simulator():
    for path in (ROOT / "controllers").rglob("*.py"):
        names = _imports(path)
        assert not any(n.split(".")[0] in ("gantry_sim", "mujoco", "rerun") for n in names), path


def test_one_module_imports_rerun_and_one_reads_mujoco_indices():
    rerun = sorted(
        str(p.relative_to(ROOT))
        for p in (ROOT / "gantry_sim").rglob("*.py")
        if any(n.split(".")[0] == "rerun" for n in _imports(p))
    )
    assert rerun and all(p.startswith("gantry_sim/output/recording/") for p in rerun), rerun
    # MuJoCo indices (name lookups) are made in the physics package alone (its modules are
    # the parts of GantryPhysics).
    lookups = sorted(
        str(p.relative_to(ROOT))
        for p in (ROOT / "gantry_sim").rglob("*.py")
        if "mj_name2id" in p.read_text() or "mj_id2name" in p.read_text()
    )
    assert lookups and all(p.startswith("gantry_sim/rig/physics/") for p in lookups), lookups


def test_one_loop_over_control_periods_the_run_engine():
    """Every run steps its environment in the run engine (gantry_sim/rig/engine.py): the
    command line's, a sweep's, the studies' and the benchmarks' (a second loop would be a
    second place to keep a run's faults, signals and sinks right)."""
    stepping = sorted(
        str(p.relative_to(ROOT))
        for p in (ROOT / "gantry_sim").rglob("*.py")
        for node in ast.walk(ast.parse(p.read_text()))
        if isinstance(node, ast.Attribute)
        and node.attr == "step"
        and (
            (isinstance(node.value, ast.Name) and node.value.id.lstrip("_").endswith("env"))
            or (isinstance(node.value, ast.Attribute) and node.value.attr.lstrip("_") == "env")
        )
    )
    assert set(stepping) == {"gantry_sim/rig/engine.py"}, stepping


# "About 500 lines at most": a module a newcomer can hold, of one concern.
MAX_MODULE_LINES = 520


def _product_modules():
    for package in ("gantry_sim", "controllers"):
        yield from (ROOT / package).rglob("*.py")


def test_no_product_module_is_over_about_500_lines():
    long = sorted(
        f"{p.relative_to(ROOT)}: {n} lines"
        for p in _product_modules()
        if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES
    )
    assert not long, "\n".join(long)


def test_no_private_name_is_imported_from_another_module():
    """A name two modules share is public where it is defined (the C extensions, private
    modules of their package, aside)."""
    private = []
    for p in _product_modules():
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module != "__future__":
                private += [
                    f"{p.relative_to(ROOT)}: {node.module}.{a.name}"
                    for a in node.names
                    if a.name.startswith("_")
                    and not a.name.startswith("__")
                    and a.name not in ("_ckernel", "_cphysics")
                ]
    assert not private, "\n".join(sorted(private))


# Positional reads the rule allows, each with its reason: (module, expression) -> why.
POSITIONAL_READS = {
    ("gantry_sim/bench/sweep.py", "walls[2]"): "a dict keyed by the number of workers",
}


def _positional_reads(path: Path) -> list[str]:
    """``path``'s reads of a tuple's field by its position: the third item or a later one of
    anything (``x[2]``), or any but the first of a call's result (``f()[1]``). A pair's two
    items, a sequence's first and array shapes (``.shape[1]``) read by position are idiom."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if not (isinstance(node, ast.Subscript) and isinstance(node.ctx, ast.Load)):
            continue
        index = node.slice
        if not (isinstance(index, ast.Constant) and type(index.value) is int):
            continue
        value = node.value
        if isinstance(value, ast.Attribute) and value.attr in ("shape", "parents"):
            continue
        if index.value >= 2 or (isinstance(value, ast.Call) and index.value >= 1):
            out.append(ast.unparse(node))
    return out


def test_no_positional_tuple_is_read_by_index():
    """Records that cross functions are named (a NamedTuple or a dataclass), not tuples whose
    fields are read by position (``stats[a][4]``, ``kernel(...)[2]``)."""
    found = [
        f"{p.relative_to(ROOT)}: {expr}"
        for p in _product_modules()
        for expr in _positional_reads(p)
        if (str(p.relative_to(ROOT)), expr) not in POSITIONAL_READS
    ]
    assert not found, "\n".join(sorted(set(found)))


def test_the_positional_read_check_finds_what_it_names(tmp_path):
    """The rule above, on a module that breaks it and one that keeps it."""
    bad = tmp_path / "bad.py"
    bad.write_text("def f(s, g):\n    return s[4] + g()[1] + s.shape[1] + s[0] + s[1]\n")
    assert _positional_reads(bad) == ["s[4]", "g()[1]"]
    good = tmp_path / "good.py"
    good.write_text("def f(s, g):\n    lo, hi = s\n    return g().applied + s.shape[2] + s[-1]\n")
    assert _positional_reads(good) == []
