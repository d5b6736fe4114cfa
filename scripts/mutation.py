"""Mutation testing of one module against its own test files, with mutmut 3 (a tool of the
developers', not a dependency: ``python -m pip install mutmut``).

Usage: python scripts/mutation.py MODULE [--tests FILE ...] [--functions NAME ...]
[--children N] [--keep DIR]

MODULE is a path such as ``gantry_sim/rig/servo.py``; its own test files are
:data:`OWN_TESTS`' (or ``--tests``). The checkout is copied to a scratch directory (``--keep``
keeps it there, and a second call with the same ``--keep`` resumes the run), the module's
``[tool.mutmut]`` section is added to the copy's pyproject.toml, ``mutmut run`` mutates it and
runs the test files against each mutant, and the counts are printed: killed, survived,
timeout, suspicious, no tests. ``mutmut show NAME`` in the copy shows a survivor.
``--functions`` mutates only the functions (or methods) named, each a name or a glob of
names (``servo_axes``, ``park``, ``_set_*``): the mutants of a module too large to test
whole in one sitting; a second call with other names, and the same ``--keep``, adds theirs.

The settings that work for this project: ``process_isolation = "forkserver"`` (with mutmut's
default fork, a test that starts a process pool, as a sweep does, fails in the forked child
with "No child processes" and is counted as a kill); ``source_paths`` both packages, so that
the C extensions built in place and the package data are copied; ``also_copy`` what the
tests read beside the packages (models/, examples/, docs/). mutmut 3 does not mutate a
decorated function, nor module-level constants, and a module-scoped fixture's work is
credited to the first test that uses it; a test that calls the module only in a subprocess is
not credited at all (its mutants are then tested by hand).
"""

from __future__ import annotations

import argparse
import fnmatch
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
T = "tests/test_gantry_sim/"
C = "tests/test_controllers/"
OWN_TESTS = {
    "gantry_sim/rig/servo.py": [T + "test_servo_drive.py"],
    "gantry_sim/rig/belt.py": [
        T + "test_belt.py",
        T + "test_belt_tracker.py",
        T + "test_belt_controller.py",
    ],
    "gantry_sim/sweep/results.py": [T + "test_sweep.py", T + "test_sweep_resume.py"],
    # the loop analysis package's modules, each with the analysis command's tests
    **{
        f"gantry_sim/runs/analysis/{part}.py": [T + "test_analyze.py"]
        for part in ("report", "sources", "document")
    },
    # the physics package's parts (GantryPhysics), each with the physics' tests
    **{
        f"gantry_sim/rig/physics/{part}.py": [
            T + "test_native_physics.py",
            T + "test_servo_drive.py",
            T + "test_rig_effects.py",
            T + "test_model.py",
            T + "test_pick_and_place.py",
            T + "test_physics_mutants.py",
        ]
        for part in ("core", "drives", "effects", "rig_parameters", "scene")
    },
    # the loop analysis's margins (stability_margins, its grid _segments, _bisect)
    "controllers/analysis/margins.py": [
        C + "test_analysis_parts.py",
        C + "test_margins.py",
        C + "test_loop_shapes.py",
    ],
    # the period memory's and the feedforward generators' lowering, each with the tests of
    # both (the feedforward generators' steps are memory steps too)
    **{
        f"controllers/{part}.py": [
            C + "test_period_memory.py",
            C + "test_feedforward.py",
        ]
        for part in ("memory_rows", "memory_lowering", "feedforward_lowering")
    },
    # the Riccati solvers (doubling, suspect modes, the order limit) with their own contract
    # tests; test_large_models' end-to-end designs call them too, at seconds per mutant
    "controllers/riccati.py": [C + "test_riccati.py"],
    # the NMSS/DOB design (weights, stabilizability, the numerator on the history and blocks)
    "controllers/design.py": [C + "test_design.py"],
    # the periodic modes D(q^-1): the parameter rules, the polynomial, both realizations
    "controllers/internal_model.py": [C + "test_internal_model.py"],
    # the plant model: the coefficient rules, from_control, the realizations of eq. (1)
    "controllers/plant.py": [C + "test_plant.py"],
    # the controllers built from a design (NMSS, minimal) and the PID: each with the tests
    # of its own kind, the anti-windup's and the controllers' mutants' tests
    "controllers/nmss.py": [
        C + "test_nmss.py",
        C + "test_anti_windup.py",
        C + "test_controller_mutants.py",
    ],
    "controllers/minimal.py": [
        C + "test_baselines.py",
        C + "test_anti_windup.py",
        C + "test_controller_mutants.py",
    ],
    "controllers/pid.py": [C + "test_baselines.py", C + "test_controller_mutants.py"],
    # the factories (design, build, check the loop), with the tests of the two they build
    "controllers/factory.py": [
        C + "test_nmss.py",
        C + "test_baselines.py",
        C + "test_controller_mutants.py",
    ],
    # the feedforward generators and their controller
    "controllers/feedforward.py": [C + "test_feedforward.py", C + "test_controller_mutants.py"],
    # the large models' loop responses, with the large models' tests
    "controllers/large_loop.py": [C + "test_large_models.py", C + "test_controller_mutants.py"],
    # the kernels' Python sources and their compile: the kernels' tests, and those of the
    # period memory's and the feedforward generators' sources (memory_source, generator_source)
    "controllers/kernel_python.py": [
        C + "test_kernel.py",
        C + "test_ckernel.py",
        C + "test_kernel_fuzz.py",
        C + "test_period_memory.py",
        C + "test_feedforward.py",
        C + "test_controller_mutants.py",
    ],
    # the C kernels' program and the choice of backend (its refusal is in test_kernel.py)
    "controllers/kernel_c.py": [
        C + "test_ckernel.py",
        C + "test_kernel.py",
        C + "test_kernel_fuzz.py",
        C + "test_controller_mutants.py",
    ],
    # the plug-in RC's period memory (the Python reference beside the C one)
    "controllers/period_memory.py": [C + "test_period_memory.py"],
    # the kernels' row kinds and their lowering (RowLowering), with the kernels' tests in
    # Python and in C, and the period memory's (whose rows are lowered by the same code)
    **{
        f"controllers/{part}.py": [
            C + "test_kernel.py",
            C + "test_ckernel.py",
            C + "test_period_memory.py",
        ]
        for part in ("kernel_lowering", "kernel_rows")
    },
    # the C export's parts, each with the export's tests and the exported plug-in RC's
    **{
        f"controllers/{part}.py": [
            C + "test_export.py",
            C + "test_export_mutants.py",
            C + "test_period_memory.py",
        ]
        for part in ("export_rows", "export_memory", "export_feedforward", "export")
    },
}
ALSO_COPY = ["models", "examples", "docs", "scripts", "README.md", "CHANGELOG.md", "mkdocs.yml"]
_IGNORED = shutil.ignore_patterns(".git", "mutants*", "__pycache__", "*.egg-info")
_TOP_LEVEL = {"site", "runs"}  # the checkout's own outputs; gantry_sim/runs is a package


def _ignore(directory: str, names: list[str]) -> set[str]:
    """What the copy leaves out: the patterns at every depth, the outputs at the top only."""
    skipped = set(_IGNORED(directory, names))
    if Path(directory).resolve() == ROOT:
        skipped |= _TOP_LEVEL & set(names)
    return skipped


def _globs(module: str, functions: list[str]) -> list[str]:
    """mutmut's names of the mutants of ``functions`` in ``module``: ``pkg.mod.x_NAME__mutmut_N``
    for a function, ``pkg.mod.xǁClassǁNAME__mutmut_N`` for a method."""
    prefix = module.removesuffix(".py").replace("/", ".")
    return [f"{prefix}.x{owner}{name}__mutmut_*" for name in functions for owner in ("_", "*ǁ")]


def _config(module: str, tests: list[str]) -> str:
    def toml_list(items):
        return "[" + ", ".join(f'"{i}"' for i in items) + "]"

    return "\n".join(
        [
            "",
            "[tool.mutmut]",
            'source_paths = ["gantry_sim", "controllers"]',
            f"only_mutate = {toml_list([module])}",
            f"also_copy = {toml_list([p for p in ALSO_COPY if (ROOT / p).exists()])}",
            # "-n 0": the tests in mutmut's own process (the suite's addopts ask for workers)
            'pytest_add_cli_args = ["-m", "not slow", "-p", "no:cacheprovider", "-x", "-q", '
            '"-n", "0"]',
            f"pytest_add_cli_args_test_selection = {toml_list(tests)}",
            'process_isolation = "forkserver"',
            "",
        ]
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("module", help="the module to mutate, e.g. gantry_sim/rig/servo.py")
    parser.add_argument("--tests", nargs="+", help="its own test files (default: OWN_TESTS)")
    parser.add_argument(
        "--functions", nargs="+", default=[], help="mutate only these functions (names, globs)"
    )
    parser.add_argument("--children", type=int, default=1, help="mutants tested at once")
    parser.add_argument("--keep", type=Path, help="the scratch copy's directory (kept)")
    args = parser.parse_args()
    if shutil.which("mutmut") is None:
        print("mutation.py: mutmut is not installed: python -m pip install mutmut", file=sys.stderr)
        return 2
    if not (ROOT / args.module).is_file():
        print(f"mutation.py: {args.module} is not a file of the checkout", file=sys.stderr)
        return 2
    tests = args.tests or OWN_TESTS.get(args.module)
    if not tests:
        print(
            f"mutation.py: no own test files known for {args.module}: give --tests",
            file=sys.stderr,
        )
        return 2
    work = args.keep or Path(tempfile.mkdtemp(prefix="gantry-mutation-"))
    copy = work / "repo"
    if not copy.exists():
        shutil.copytree(ROOT, copy, ignore=_ignore)
        with open(copy / "pyproject.toml", "a", encoding="utf-8") as f:
            f.write(_config(args.module, tests))
    globs = _globs(args.module, args.functions)
    run = subprocess.run(
        [
            "mutmut",
            "run",
            "--max-children",
            str(args.children),
            *globs,
        ],
        cwd=copy,
    )
    if run.returncode not in (0, 1):
        return run.returncode
    results = subprocess.run(
        ["mutmut", "results", "--all", "true"], cwd=copy, capture_output=True, text=True
    )
    counts: dict[str, int] = {}
    for line in results.stdout.splitlines():
        if ":" in line:
            name, status = (part.strip() for part in line.rsplit(":", 1))
            if globs and not any(fnmatch.fnmatchcase(name, g) for g in globs):
                continue  # another function's mutant, not tested in this call
            counts[status] = counts.get(status, 0) + 1
    total = sum(counts.values())
    print(
        f"{args.module}: {total} mutants; "
        + ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
    )
    print(f"the copy, for mutmut show NAME: {copy}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
