"""The design cache (gantry_sim.design.cache): a hit rebuilds the controller the design would
have built, to the last bit and without scipy.linalg; anything the design depends on changes
the key; a corrupt entry, an unwritable directory and concurrent writers never fail a run."""

import dataclasses
import errno
import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

import gantry_sim
from controllers import DiscretePlant, Limits, UnstableLoopError, Weights
from gantry_sim.cli import main
from gantry_sim.config.model_file import load_model_file
from gantry_sim.design import cache, cache_entry, cache_key
from gantry_sim.design.kinds import (
    axis_weights,
    build_controller,
    build_model_controller,
    default_internal_model,
    design_model,
    drive_limits,
)

KINDS = ("nmss", "nmss-paper", "minimal")
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    """A fresh, empty cache of this test; the cache on."""
    monkeypatch.setenv(cache.CACHE_DIR_ENV, str(tmp_path / "cache"))
    monkeypatch.delenv(cache.NO_CACHE_ENV, raising=False)
    return tmp_path / "cache" / "designs"


@pytest.fixture
def designs(monkeypatch):
    """Counts the designs actually made (misses), by kind."""
    made = {"nmss": 0, "minimal": 0}
    for kind, name in (("nmss", "nmss_controller"), ("minimal", "minimal_controller")):
        real = getattr(cache, name)

        def counted(*args, _real=real, _kind=kind, **kwargs):
            made[_kind] += 1
            return _real(*args, **kwargs)

        monkeypatch.setattr(cache, name, counted)
    return made


def _entries(directory: Path) -> list[Path]:
    return sorted(directory.glob("*.npz")) if directory.exists() else []


def _fingerprint(controller) -> dict:
    """Everything of a controller that a run depends on, as exact bytes: its design's
    matrices, its kernel's source (each coefficient's repr), its analysis, and the signals of
    60 steps on a fixed error sequence that saturates now and then."""
    design = controller.design
    out = {
        f.name: np.asarray(getattr(design, f.name)).tobytes()
        for f in dataclasses.fields(design)
        if isinstance(getattr(design, f.name), np.ndarray)
    }
    out["kernel_source"] = controller.kernel_source
    out["poles"] = controller.analysis.poles.tobytes()
    out["spectral_radius"] = controller.analysis.spectral_radius
    rng = np.random.default_rng(3)
    controller.reset()
    steps = []
    for e in 2e-3 * rng.standard_normal(60):
        controller.step(float(e), 0.0)
        steps.append(tuple(controller.internals))
    controller.reset()
    out["steps"] = np.array(steps, dtype=float).tobytes()
    return out


@pytest.mark.parametrize("kind", KINDS)
def test_a_miss_designs_and_stores_a_hit_designs_nothing(kind, cache_dir, designs):
    built = "minimal" if kind == "minimal" else "nmss"
    build_controller(kind, "y")
    assert designs[built] == 1
    assert len(_entries(cache_dir)) == 1
    build_controller(kind, "y")
    assert designs[built] == 1  # read from the cache, not designed
    assert len(_entries(cache_dir)) == 1


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("axis", ["x", "z"])
def test_the_same_bits_cold_warm_and_without_the_cache(kind, axis, cache_dir, monkeypatch):
    cold = _fingerprint(build_controller(kind, axis))
    warm = _fingerprint(build_controller(kind, axis))
    monkeypatch.setenv(cache.NO_CACHE_ENV, "1")
    uncached = _fingerprint(build_controller(kind, axis))
    assert len(_entries(cache_dir)) == 1
    assert warm == cold
    assert uncached == cold


def test_the_disabled_cache_is_neither_read_nor_written(cache_dir, designs, monkeypatch):
    build_controller("nmss", "z")
    monkeypatch.setenv(cache.NO_CACHE_ENV, "1")
    build_controller("nmss", "z")
    build_controller("nmss", "y")
    assert designs["nmss"] == 3
    assert len(_entries(cache_dir)) == 1


def test_a_bad_no_cache_value_is_refused_by_name(monkeypatch):
    monkeypatch.setenv(cache.NO_CACHE_ENV, "maybe")
    with pytest.raises(ValueError, match=r"GANTRY_NO_CACHE must be 1 .* got 'maybe'"):
        build_controller("nmss", "z")


def test_the_cache_directory_follows_the_variables(tmp_path, monkeypatch):
    monkeypatch.delenv(cache.NO_CACHE_ENV, raising=False)
    monkeypatch.setenv(cache.CACHE_DIR_ENV, str(tmp_path / "mine"))
    assert cache.cache_dir() == tmp_path / "mine" / "designs"
    monkeypatch.delenv(cache.CACHE_DIR_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.cache_dir() == tmp_path / "xdg" / "gantry-rc" / "designs"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/dir")  # ignored, as XDG says
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache.cache_dir() == tmp_path / "home" / ".cache" / "gantry-rc" / "designs"
    monkeypatch.setenv(cache.NO_CACHE_ENV, "1")
    assert cache.cache_dir() is None


def _key(**changes):
    """The key of the Y axis's NMSS design, with some inputs changed."""
    plant = changes.pop("plant", design_model("y"))
    inputs = dict(
        plant=plant,
        internal_model=default_internal_model(),
        weights=axis_weights(plant, "y"),
        variant="exact",
        limits=drive_limits("y"),
        on_nonfinite="raise",
        anti_windup=True,
        allow_unstable=False,
    )
    inputs.update(changes)
    return cache_key.design_key(
        "nmss",
        inputs.pop("plant"),
        inputs.pop("internal_model"),
        inputs.pop("weights"),
        **inputs,
    )


def _nudged_plant(plant: DiscretePlant) -> DiscretePlant:
    b = list(plant.b)
    b[1] = float(np.nextafter(b[1], np.inf))  # one unit in the last place
    return dataclasses.replace(plant, b=tuple(b))


def _heavier_weight(plant: DiscretePlant) -> Weights:
    w = axis_weights(plant, "y")
    q = np.array(w.state_weight, dtype=float)
    q[0, 0] *= 2.0
    return dataclasses.replace(w, state_weight=q)


def test_the_key_is_a_function_of_the_inputs_values():
    plant = design_model("y")
    equal = DiscretePlant(a=list(plant.a), b=list(plant.b), dt=plant.dt)
    assert _key() == _key()
    assert _key(plant=equal, weights=axis_weights(plant, "y")) == _key()


@pytest.mark.parametrize(
    "change",
    [
        "model coefficient",
        "weight",
        "observer weight",
        "harmonics",
        "realization",
        "variant",
        "limits",
        "anti-windup",
        "allow unstable",
        "on non-finite",
    ],
)
def test_the_key_changes_with_any_input(change):
    plant = design_model("y")
    changes = {
        "model coefficient": {"plant": _nudged_plant(plant)},
        "weight": {"weights": _heavier_weight(plant)},
        "observer weight": {
            "weights": dataclasses.replace(axis_weights(plant, "y"), observer_input_weight=2e-4)
        },
        "harmonics": {"internal_model": default_internal_model(9)},
        "realization": {
            "internal_model": dataclasses.replace(default_internal_model(), realization="companion")
        },
        "variant": {"variant": "paper"},
        "limits": {"limits": Limits(-9.0, 10.0)},
        "anti-windup": {"anti_windup": False},
        "allow unstable": {"allow_unstable": True},
        "on non-finite": {"on_nonfinite": "hold"},
    }[change]
    assert _key(**changes) != _key()


def _edited_file(monkeypatch, parts: tuple[str, str]) -> None:
    """cache_key reads the file ending in ``parts`` (package, file name) with a line added."""
    real = cache_key._read_bytes

    def edited(path):
        data = real(path)
        return data + b"\n# edited" if Path(path).parts[-2:] == parts else data

    monkeypatch.setattr(cache_key, "_read_bytes", edited)


@pytest.mark.parametrize(
    "what",
    [
        "gantry-rc version",
        "numpy version",
        "scipy version",
        "python-control version",
        "BLAS kernels",
        "controllers source",
    ],
)
def test_the_key_changes_with_the_versions(what, monkeypatch):
    before = _key()
    if what == "gantry-rc version":
        monkeypatch.setattr(gantry_sim, "__version__", gantry_sim.__version__ + ".post1")
    elif what == "numpy version":
        monkeypatch.setattr(np, "__version__", np.__version__ + ".post1")
    elif what == "scipy version":
        _edited_file(monkeypatch, ("scipy", "version.py"))
    elif what == "python-control version":
        _edited_file(monkeypatch, ("control", "_version.py"))
    elif what == "controllers source":  # a checkout under development
        _edited_file(monkeypatch, ("controllers", "design.py"))
    else:
        # another choice of BLAS kernels than the environment's own
        now = os.environ.get("OPENBLAS_CORETYPE")
        monkeypatch.setenv("OPENBLAS_CORETYPE", "Sandybridge" if now == "Haswell" else "Haswell")
    cache_key.environment_fingerprint.cache_clear()
    try:
        assert _key() != before
    finally:
        monkeypatch.undo()
        cache_key.environment_fingerprint.cache_clear()
    assert _key() == before


def test_a_changed_model_coefficient_is_designed_afresh(cache_dir, designs):
    plant = design_model("z")
    im = default_internal_model()
    first = build_model_controller("nmss", plant, im, weights=axis_weights(plant, "z"))
    nudged = _nudged_plant(plant)
    second = build_model_controller("nmss", nudged, im, weights=axis_weights(nudged, "z"))
    assert designs["nmss"] == 2
    assert len(_entries(cache_dir)) == 2
    assert second.design.plant == nudged
    assert _fingerprint(first)["kernel_source"] != _fingerprint(second)["kernel_source"]


def _corrupt(path: Path, how: str, controller) -> None:
    data = path.read_bytes()
    if how == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif how == "empty":
        path.write_bytes(b"")
    elif how == "garbage":
        path.write_bytes(b"not an npz file at all" * 10)
    elif how == "fifo":  # a FIFO in the entry's place: opening it to read would block
        path.unlink()
        os.mkfifo(path)
    elif how == "flipped byte":
        # A byte of a stored gain (the arrays are stored as they are): caught by the checksum.
        i = data.index(controller.design.implemented_gain.tobytes()[:16]) + 5
        path.write_bytes(data[:i] + bytes([data[i] ^ 0x01]) + data[i + 1 :])
    elif how == "another entry":
        other = {
            "design.A_m": np.eye(2),
            "meta.key": np.array("0" * 64),
            "meta.checksum": np.array(""),
            "meta.format": np.array("1"),
        }
        with path.open("wb") as f:
            np.savez(f, **other)


@pytest.mark.parametrize(
    "how", ["truncated", "empty", "garbage", "flipped byte", "another entry", "fifo"]
)
def test_a_corrupt_entry_is_a_miss_and_is_rewritten(how, cache_dir, designs):
    controller = build_controller("nmss", "z")
    reference = _fingerprint(controller)
    (entry,) = _entries(cache_dir)
    _corrupt(entry, how, controller)
    again = _fingerprint(build_controller("nmss", "z"))
    assert designs["nmss"] == 2  # designed afresh
    assert again == reference
    # Rewritten whole: the next build is a hit again.
    build_controller("nmss", "z")
    assert designs["nmss"] == 2
    assert _entries(cache_dir) == [entry]


def test_a_flipped_byte_anywhere_gives_the_same_controller_or_a_miss(cache_dir):
    """Whatever byte of an entry is damaged (data, headers, the zip's directory), the build
    gives the controller designed afresh: the damage is detected, or it is harmless (a
    timestamp)."""
    reference = _fingerprint(build_controller("nmss", "z"))
    (entry,) = _entries(cache_dir)
    whole = entry.read_bytes()
    for i in range(0, len(whole), max(1, len(whole) // 40)):
        entry.write_bytes(whole[:i] + bytes([whole[i] ^ 0x10]) + whole[i + 1 :])
        assert _fingerprint(build_controller("nmss", "z")) == reference, i


def test_an_entry_with_wrong_shapes_but_a_valid_checksum_is_a_miss(cache_dir, designs):
    controller = build_controller("nmss", "z")
    reference = _fingerprint(controller)
    (entry,) = _entries(cache_dir)
    key = entry.stem.removeprefix("nmss-")
    design = controller.design
    arrays = cache_entry.read_entry(entry, key, "nmss", design.plant, design.internal_model)
    assert arrays is not None
    arrays["design.implemented_gain"] = arrays["design.implemented_gain"][:-1]
    cache_entry.write_entry(entry.parent, entry, key, arrays)
    assert _fingerprint(build_controller("nmss", "z")) == reference
    assert designs["nmss"] == 2


def test_an_unstable_design_is_refused_and_never_cached(cache_dir):
    # The literal realization of case study 1, b in mm, is unstable (spectral radius 1.194).
    model = load_model_file("case-study-1-mm")
    plant, im, w = model.plant, model.internal_model, model.weights
    for _ in range(2):
        with pytest.raises(UnstableLoopError, match=r"1\.194"):
            build_model_controller("nmss-paper", plant, im, weights=w)
    assert _entries(cache_dir) == []
    allowed = build_model_controller("nmss-paper", plant, im, weights=w, allow_unstable=True)
    warm = build_model_controller("nmss-paper", plant, im, weights=w, allow_unstable=True)
    assert len(_entries(cache_dir)) == 1
    assert not warm.analysis.stable
    assert _fingerprint(warm) == _fingerprint(allowed)


def _summary_without_timings(path: Path) -> dict:
    summary = json.loads(path.read_text())
    for key in ("wall_time_s", "setup_s", "loop_s", "realtime_factor"):
        summary.pop(key, None)
    return summary


@pytest.mark.parametrize("where", ["under a file", "read-only"])
def test_an_unwritable_cache_does_not_fail_the_run(where, tmp_path, monkeypatch):
    monkeypatch.delenv(cache.NO_CACHE_ENV, raising=False)
    if where == "under a file":
        blocker = tmp_path / "a-file"
        blocker.write_text("")
        monkeypatch.setenv(cache.CACHE_DIR_ENV, str(blocker / "cache"))
    else:
        ro = tmp_path / "ro"
        (ro / "designs").mkdir(parents=True)
        (ro / "designs").chmod(0o555)
        monkeypatch.setenv(cache.CACHE_DIR_ENV, str(ro))
        if os.geteuid() == 0:  # root writes into it anyway: a read-only file system then

            def read_only(*args, **kwargs):
                raise OSError(errno.EROFS, "Read-only file system")

            monkeypatch.setattr(cache_entry, "mkstemp", read_only)
    args = ["run", "pick-and-place-ideal", "--cycles", "1", "--seed", "2"]
    assert main([*args, "--out", str(tmp_path / "unwritable")]) == 0
    monkeypatch.setenv(cache.NO_CACHE_ENV, "1")
    assert main([*args, "--out", str(tmp_path / "uncached")]) == 0
    a = (tmp_path / "unwritable" / "series.f64").read_bytes()
    b = (tmp_path / "uncached" / "series.f64").read_bytes()
    assert a == b
    assert _summary_without_timings(tmp_path / "unwritable" / "summary.json") == (
        _summary_without_timings(tmp_path / "uncached" / "summary.json")
    )


def test_a_full_disk_does_not_fail_a_design(cache_dir, monkeypatch):
    def full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(cache_entry.np, "savez", full)
    reference = _fingerprint(build_controller("nmss", "z"))
    assert _entries(cache_dir) == []
    assert list(cache_dir.iterdir()) == []  # no temporary file left behind
    monkeypatch.setenv(cache.NO_CACHE_ENV, "1")
    assert _fingerprint(build_controller("nmss", "z")) == reference


def test_readers_never_see_half_an_entry_while_it_is_rewritten(cache_dir):
    """A writer rewrites one entry over and over while a reader reads it: every read is the
    whole entry (written in place, a reader would see it truncated)."""
    controller = build_controller("nmss", "y")
    (entry,) = _entries(cache_dir)
    key = entry.stem.removeprefix("nmss-")
    arrays = cache_entry.entry_arrays(controller)
    plant, im = controller.design.plant, controller.design.internal_model
    stop = threading.Event()

    def write():
        while not stop.is_set():
            cache_entry.write_entry(cache_dir, entry, key, arrays)

    writer = threading.Thread(target=write)
    writer.start()
    try:
        reads = [cache_entry.read_entry(entry, key, "nmss", plant, im) for _ in range(300)]
    finally:
        stop.set()
        writer.join()
    assert all(r is not None for r in reads)
    gains = {r["design.implemented_gain"].tobytes() for r in reads}
    assert gains == {arrays["design.implemented_gain"].tobytes()}
    assert [p.name for p in cache_dir.iterdir()] == [entry.name]


_DESIGN_ALL = """
import hashlib, sys
from gantry_sim.design.kinds import default_controllers
controllers = default_controllers()
print(hashlib.sha256("".join(c.kernel_source for c in controllers.values()).encode()).hexdigest())
print("scipy.linalg" in sys.modules)
"""


def _python(code: str, env: dict, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, *args, "-c", code],
        env=env,
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _env(**extra) -> dict:
    """This process's environment with the cache on and this checkout first on the path."""
    env = {k: v for k, v in os.environ.items() if k != cache.NO_CACHE_ENV}
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    env.update(extra)
    return env


def test_concurrent_writers_agree_and_leave_whole_entries(tmp_path):
    env = _env(GANTRY_CACHE_DIR=str(tmp_path / "cache"))
    procs = [_python(_DESIGN_ALL, env) for _ in range(3)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0, 0], [err for _, err in outs]
    digests = {out.split()[0] for out, _ in outs}
    assert len(digests) == 1
    directory = tmp_path / "cache" / "designs"
    assert len(_entries(directory)) == 3
    assert [p for p in directory.iterdir() if p.suffix != ".npz"] == []
    # A fourth process reads them all: the same controllers, and no design.
    out, err = _python(_DESIGN_ALL, env).communicate(timeout=300)
    assert out.split() == [digests.pop(), "False"], err


def test_a_warm_start_imports_no_scipy_linalg(tmp_path):
    env = _env(GANTRY_CACHE_DIR=str(tmp_path / "cache"))
    cold, err = _python(_DESIGN_ALL, env).communicate(timeout=300)
    assert cold.split()[1] == "True", err  # the designs need scipy's Riccati solver
    warm, err = _python(_DESIGN_ALL, env).communicate(timeout=300)
    assert warm.split() == [cold.split()[0], "False"], err
    off = _env(GANTRY_CACHE_DIR=str(tmp_path / "cache"), GANTRY_NO_CACHE="1")
    uncached, err = _python(_DESIGN_ALL, off).communicate(timeout=300)
    assert uncached.split() == cold.split(), err  # off: designed, the same controllers


def test_a_warm_run_without_a_recording_imports_none_of_the_heavy_libraries(tmp_path, cache_dir):
    """``gantry-sim run`` with its designs cached and no --rrd loads neither scipy.linalg
    nor python-control, matplotlib or rerun (read from ``python -X importtime``)."""
    for axis in "xyz":  # warmed in this process: the command computes the same keys
        build_controller("nmss", axis)
    env = _env(GANTRY_CACHE_DIR=str(cache_dir.parent))
    args = ("-X", "importtime", "-m", "gantry_sim", "run", "pick-and-place", "--cycles", "1")
    proc = subprocess.run(
        [sys.executable, *args, "--out", str(tmp_path / "run")],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    imported = {
        line.rsplit("|", 1)[1].strip()
        for line in proc.stderr.splitlines()
        if line.startswith("import time:")
    }
    assert "mujoco" in imported and "gantry_sim.design.cache" in imported  # read as meant
    heavy = sorted(
        m
        for m in imported
        if m == "scipy.linalg" or m.split(".")[0] in ("control", "matplotlib", "rerun")
    )
    assert heavy == []


def _fill(directory: Path, n: int, size: int, start: float = 1e9) -> list[Path]:
    """``n`` entry files of ``size`` bytes, the i-th last modified at ``start + i`` s."""
    directory.mkdir(parents=True, exist_ok=True)
    out = []
    for i in range(n):
        p = directory / f"nmss-{i:04d}.npz"
        p.write_bytes(b"\0" * size)
        os.utime(p, (start + i, start + i))
        out.append(p)
    return out


def test_the_cache_is_pruned_least_recently_used_first(tmp_path):
    # Past a bound, the oldest entries go until the cache is within three quarters of it;
    # a stale temporary file (a writer that died) goes too, a fresh one (a writer at work)
    # stays. Within the bounds nothing is removed.
    d = tmp_path / "designs"
    paths = _fill(d, 10, 1000)
    assert cache_entry.prune(d, max_bytes=10_000, max_entries=10) == []
    removed = cache_entry.prune(d, max_bytes=8_000, max_entries=100)
    assert removed == paths[:4]  # 10 kB -> 6 kB: at most 0.75 * 8 kB
    assert _entries(d) == paths[4:]
    stale, fresh = d / ".tmp-a.npz", d / ".tmp-b.npz"
    stale.write_bytes(b"x")
    fresh.write_bytes(b"x")
    os.utime(stale, (1e9, 1e9))
    now = 1e9 + cache_entry.STALE_TMP_S + 1
    os.utime(fresh, (now, now))
    removed = cache_entry.prune(d, max_bytes=10**9, max_entries=4, now=now)
    assert set(removed) == {stale, *paths[4:7]}  # 6 entries -> 3 (0.75 * 4)
    assert fresh.exists() and [p for p in _entries(d) if p != fresh] == paths[7:]


def test_a_hit_renews_its_entry_and_the_entry_just_written_is_kept(cache_dir):
    # The entry a design writes is not pruned by its own write, whatever its age, and a hit
    # marks an entry as recently used: the older ones go first.
    c = build_controller("nmss", "y")
    (mine,) = _entries(cache_dir)
    old = _fill(cache_dir, 5, mine.stat().st_size)
    os.utime(mine, (1.0, 1.0))  # older than every other
    build_controller("nmss", "y")  # a hit: renewed
    assert mine.stat().st_mtime > old[-1].stat().st_mtime
    os.utime(mine, (1.0, 1.0))
    cache_entry.prune(cache_dir, max_bytes=10**9, max_entries=4, keep=mine)
    assert mine in _entries(cache_dir) and len(_entries(cache_dir)) == 3
    assert _fingerprint(build_controller("nmss", "y")) == _fingerprint(c)
