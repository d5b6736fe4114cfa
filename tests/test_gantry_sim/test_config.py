"""The configuration schema: every table and key of scenario and model files refused when it
breaks its rule (with the file, the key path and the rule named, never a traceback), values
never coerced, files that are not small regular UTF-8 TOML files refused, and the paper's
printed models read from one data file each."""

import copy
import json
import math
import os
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers import DiscretePlant, InternalModel, Weights
from gantry_sim.cli import main
from gantry_sim.config.model_file import ModelFile, ModelFileError, load_model_file
from gantry_sim.config.scenario import LoopScenario, Scenario, ScenarioError, load_scenario
from gantry_sim.config.schema import Items, Number, SchemaError, Whole, key_path, show
from gantry_sim.design.kinds import KINDS
from gantry_sim.design.names import is_import_path
from gantry_sim.rig.mjcf import AXES
from gantry_sim.rig.task import TaskSpec

PAPER_DATA = Path(__file__).resolve().parents[2] / "gantry_sim" / "paper" / "data"


# --- Writing documents ------------------------------------------------------------------------


def _key(k: str) -> str:
    return json.dumps(k, ensure_ascii=False).replace("\x7f", "\\u007f")


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return (
            "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
        )
    if isinstance(v, str):
        return _key(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    return v.isoformat()  # dates, times, datetimes


def to_toml(doc: dict) -> str:
    """``doc`` as TOML: each top-level key with an inline value (inline tables, arrays)."""
    return "".join(f"{_key(k)} = {_value(v)}\n" for k, v in doc.items())


def _write(directory: Path, doc_or_text, name: str = "doc.toml") -> Path:
    path = directory / name
    text = doc_or_text if isinstance(doc_or_text, str) else to_toml(doc_or_text)
    path.write_text(text, encoding="utf-8")
    return path


# --- Documents with every table and key -------------------------------------------------------

TASK = {f: float(getattr(TaskSpec(), f)) for f in TaskSpec.__dataclass_fields__}

GANTRY_FULL = {
    "scenario": {"description": "every key", "plant": "gantry", "cycles": 3, "seed": 1},
    "noise": {"std": 1e-5},
    "task": TASK,
    "axes": {
        "x": {
            "controller": "nmss",
            "model": "reference",
            "harmonics": 5,
            "params": {"harmonics": 4},
            "disturbance": {"kind": "step", "amplitude": 0.5, "start_s": 1.0},
        },
        "y": {
            "controller": "plugin-rc",
            "params": {"gain": 1.0, "lead": 2, "period": 200},
            "disturbance": {"kind": "square", "amplitude": 0.3, "period_s": 2.0, "start_s": 0.5},
        },
        "z": {
            "controller": "pid",
            "params": {
                "kp": 1.0,
                "ki": 0.1,
                "kd": 0.0,
                "derivative_filter": 0.02,
                "tracking_gain": 1.0,
            },
            "disturbance": {
                "kind": "sines",
                "amplitudes": [0.2, 0.1],
                "frequencies_hz": [0.5, 1.5],
                "phases_deg": [10.0, 0.0],
                "start_s": 0.0,
            },
        },
    },
    "switch": [{"axis": "x", "at_s": 2.0, "controller": "pid"}],
    "payload": {"mass_kg": 0.05, "at_s": 3.0},
}

PLANT_FULL = {"a": [-1.9, 1.15, -0.225], "b": [1.0, -0.4, 0.03], "dt": 0.01, "input_delay": 1}
INTERNAL_MODEL_FULL = {
    "period": 200,
    "harmonics": [1, 2],
    "dc": True,
    "frequencies": [0.5],
    "realization": "modal",
}
DESIGN_FULL = {
    "state_weight": 2.0,
    "input_weight": 1.0,
    "observer_state_weight": 1.0,
    "observer_input_weight": 0.1,
}

TF_FULL = {
    "scenario": {
        "description": "every key",
        "plant": "transfer-function",
        "steps": 50,
        "seed": 2,
        "axis": "x",
        "cycle_samples": 200,
    },
    "noise": {"std": 0.01},
    "plant": PLANT_FULL,
    "controller": {
        "kind": "minimal",
        "lower": -2.5,
        "upper": 2.5,
        "internal_model": INTERNAL_MODEL_FULL,
        "design": DESIGN_FULL,
    },
    "reference": {"kind": "task", "axis": "x", "scale": 1000.0},
    "disturbance": {"kind": "square", "amplitude": 1.0, "period_s": 3.0, "start_s": 1.0},
}

MODEL_FULL = {"plant": PLANT_FULL, "internal_model": INTERNAL_MODEL_FULL, "design": DESIGN_FULL}


def test_documents_with_every_key_load_as_written(tmp_path):
    sc = load_scenario(_write(tmp_path, GANTRY_FULL, "gantry.toml"))
    assert isinstance(sc, Scenario) and sc.name == "gantry"
    assert (sc.description, sc.cycles, sc.duration_s, sc.seed) == ("every key", 3, None, 1)
    assert sc.noise_std == 1e-5 and sc.task == TaskSpec()
    assert sc.controllers == {"x": "nmss", "y": "plugin-rc", "z": "pid"}
    assert sc.models == {"x": "reference"} and sc.harmonics == {"x": 5}
    assert sc.params["y"] == {"gain": 1.0, "lead": 2, "period": 200}
    assert isinstance(sc.params["y"]["lead"], int) and isinstance(sc.params["z"]["kd"], float)
    assert sc.disturbances["x"](1.0) == 0.5 and sc.disturbances["y"](0.6) == 0.3
    assert sc.disturbances["z"].phases_deg == (10.0, 0.0)
    assert sc.switches == (("x", 2.0, "pid"),) and sc.payload == (3.0, 0.05)

    duration = copy.deepcopy(GANTRY_FULL)
    duration["scenario"] = {"duration_s": 2.5}
    sc = load_scenario(_write(tmp_path, duration, "duration.toml"))
    assert (sc.cycles, sc.duration_s, sc.seed, sc.description) == (None, 2.5, 0, "")

    loop = load_scenario(_write(tmp_path, TF_FULL, "loop.toml"))
    assert isinstance(loop, LoopScenario)
    assert (loop.steps, loop.seed, loop.axis, loop.cycle_samples) == (50, 2, "x", 200)
    assert loop.plant == DiscretePlant(a=(-1.9, 1.15, -0.225), b=(1.0, -0.4, 0.03), dt=0.01,
                                       input_delay=1)  # fmt: skip
    assert loop.internal_model == InternalModel(
        period=200, harmonics=(1, 2), dc=True, frequencies=(0.5,), realization="modal"
    )
    assert loop.weights == Weights(2.0, 1.0, 1.0, 0.1)
    assert loop.kind == "minimal" and loop.limits == (-2.5, 2.5) and loop.noise_std == 0.01
    np.testing.assert_array_equal(loop.reference, TaskSpec().references()["x"] * 1000.0)
    assert loop.disturbance(1.5) == 1.0

    model = load_model_file(_write(tmp_path, MODEL_FULL, "model.toml"))
    assert isinstance(model, ModelFile)
    assert (model.plant, model.internal_model, model.weights) == (
        loop.plant,
        loop.internal_model,
        loop.weights,
    )


def test_defaults_fill_what_is_left_out(tmp_path):
    sc = load_scenario(_write(tmp_path, "", "empty.toml"))
    # The servo drives by default, their measurement the encoder's count: no noise.
    assert sc.drive == "servo"
    assert (sc.cycles, sc.seed, sc.noise_std, sc.payload, sc.switches) == (30, 0, 0.0, None, ())
    assert sc.controllers == dict.fromkeys(AXES, "nmss")
    loop = load_scenario(
        _write(
            tmp_path,
            {
                "scenario": {"plant": "transfer-function", "steps": 5},
                "plant": {"paper": "case-study-2"},
            },
            "loop.toml",
        )
    )
    assert (loop.axis, loop.kind, loop.reference, loop.disturbance) == ("plant", "nmss", 0.0, None)
    assert loop.limits == (-math.inf, math.inf) and loop.noise_std == 0.0
    assert loop.internal_model == InternalModel() and loop.weights == Weights()


# --- Every key with wrong values: the systematic matrix -----------------------------------------


def _leaves(doc, path=()):
    """(path, value) of every key of ``doc``, tables and arrays of tables included."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield (*path, k), v
            if isinstance(v, dict):
                yield from _leaves(v, (*path, k))
            if isinstance(v, list) and v and isinstance(v[0], dict):
                for i, item in enumerate(v):
                    yield (*path, k, i), item
                    yield from _leaves(item, (*path, k, i))


def _set(doc, path, value):
    doc = copy.deepcopy(doc)
    node = doc
    for part in path[:-1]:
        node = node[part]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return doc


_DELETE = object()
HUGE = 10**30


def _wrong_values(path, value) -> list:
    """Values of the wrong type (or out of range) for the key at ``path`` holding ``value``."""
    table = {"v": 1.0}
    if isinstance(value, bool):
        return [1, 0.0, "true", [True], table]
    if isinstance(value, int):
        return [2.7, 200.0, "3", True, HUGE, -HUGE, [1], table, math.nan, -1]
    if isinstance(value, float):
        return ["1.0", True, [1.0], table, math.nan, math.inf, -math.inf, "", 10**400]
    if isinstance(value, str):
        bad = [5, True, 1.5, ["x"], table]
        if path[-1] == "axis" and path[0] == "scenario":  # a name
            bad += ["", "a b", "x=y"]
        elif path[-1] != "description":  # one of a set of names
            bad += ["", "no-such-name", value.upper() + " "]
        return bad
    if isinstance(value, list) and value and isinstance(value[0], dict):
        return [3, "x", {"axis": "x"}, [1, 2], [[]]]
    if isinstance(value, list):
        item = [1.5] if isinstance(value[0], int) else ["x"]
        bad = ["12", 12, table, item, [True], [table], [[1]], [math.nan]]
        if isinstance(value[0], int):
            bad += [[2.0], ["1"], [HUGE], [0]]
        return bad
    if isinstance(value, dict):
        return [5, "x", [1], True, 1.5, [table]]
    raise AssertionError(value)


def _cases(name, doc):
    for path, value in _leaves(doc):
        for bad in _wrong_values(path, value):
            yield pytest.param(doc, path, bad, id=f"{name}:{key_path(path)}={show(bad, 20)}")


MATRIX = [
    *_cases("gantry", GANTRY_FULL),
    *_cases("loop", TF_FULL),
    *_cases("model", MODEL_FULL),
]


def _load(doc, path):
    return (load_model_file if "internal_model" in doc else load_scenario)(path)


@pytest.mark.parametrize("doc,where,bad", MATRIX)
def test_a_wrong_value_anywhere_is_refused_naming_the_file_and_the_key(tmp_path, doc, where, bad):
    path = _write(tmp_path, _set(doc, where, bad))
    with pytest.raises((ScenarioError, ModelFileError)) as info:
        _load(doc, path)
    message = str(info.value)
    assert message.startswith(f"{path}: ")
    assert key_path(where) in message, message


def test_the_matrix_covers_every_key_of_both_formats():
    assert len(MATRIX) > 400
    keys = {key_path(p) for p, _ in _leaves(GANTRY_FULL)}
    assert {"axes.x.params.harmonics", "axes.y.params.lead", "switch[0].at_s", "payload"} <= keys
    keys = {key_path(p) for p, _ in _leaves(TF_FULL)}
    assert {"controller.internal_model.harmonics", "controller.design.input_weight"} <= keys


def _required(doc):
    """Paths of the keys a document cannot do without."""
    if "internal_model" in doc:
        return [("plant",), ("internal_model",), ("plant", "a"), ("plant", "b"), ("plant", "dt")]
    if doc["scenario"].get("plant") == "transfer-function":
        return [("scenario", "steps"), ("plant",),
                ("plant", "a"), ("plant", "dt"), ("reference", "kind"), ("reference", "axis"),
                ("disturbance", "kind")]  # fmt: skip
    return [("switch", 0, "axis"), ("switch", 0, "at_s"), ("switch", 0, "controller"),
            ("axes", "x", "disturbance", "kind")]  # fmt: skip


@pytest.mark.parametrize(
    "doc,where",
    [(d, p) for d in (GANTRY_FULL, TF_FULL, MODEL_FULL) for p in _required(d)],
    ids=lambda v: key_path(v) if isinstance(v, tuple) else "",
)
def test_a_missing_required_key_is_named(tmp_path, doc, where):
    path = _write(tmp_path, _set(doc, where, _DELETE))
    with pytest.raises((ScenarioError, ModelFileError)) as info:
        _load(doc, path)
    message = str(info.value)
    assert str(path) in message and "missing" in message and key_path(where) in message, message


@pytest.mark.parametrize(
    "doc,where",
    [
        (d, p)
        for d in (GANTRY_FULL, TF_FULL, MODEL_FULL)
        for p in [()] + [p for p, v in _leaves(d) if isinstance(v, dict)]
    ],
    ids=lambda v: key_path(v) or "top" if isinstance(v, tuple) else "",
)
def test_an_unknown_key_in_any_table_is_named_with_the_known_ones(tmp_path, doc, where):
    path = _write(tmp_path, _set(doc, (*where, "bogus"), 1))
    with pytest.raises((ScenarioError, ModelFileError)) as info:
        _load(doc, path)
    message = str(info.value)
    assert f"unknown key {key_path((*where, 'bogus'))}; known: " in message, message
    assert str(path) in message


# --- Hand-written bad documents -----------------------------------------------------------------

G = '[scenario]\ncycles = 2\n[axes.x]\ncontroller = "nmss"\n'
TF = (
    '[scenario]\nplant = "transfer-function"\nsteps = 10\n'
    "[plant]\na = [-1.9, 1.15, -0.225]\nb = [1.0, -0.4, 0.03]\ndt = 1.0\n"
)
M = (
    "[plant]\na = [-1.9, 1.15, -0.225]\nb = [1.0, -0.4, 0.03]\ndt = 1.0\n"
    "[internal_model]\ndc = true\n"
)

BAD_SCENARIOS = [
    # a scalar where a table belongs (tracebacks before the schema)
    ("noise = 5\n", "noise must be a table; got 5"),
    ("axes = 5\n", "axes must be a table; got 5"),
    ("switch = 3\n", "switch must be an array of tables ([[switch]]); got 3"),
    ("[axes]\nx = 3\n", "axes.x must be a table; got 3"),
    ("payload = 5\n", "payload must be a table; got 5"),
    ("switch = [1, 2]\n", "switch[0] must be a table; got 1"),
    ('scenario = "x"\n', 'scenario must be a table; got "x"'),
    ("task = [1.0]\n", "task must be a table; got [1.0]"),
    (G + "params = 3\n", "axes.x.params must be a table; got 3"),
    (G + 'disturbance = "step"\n', 'axes.x.disturbance must be a table; got "step"'),
    (TF + "[controller]\ninternal_model = 1\n", "controller.internal_model must be a table"),
    (TF + "[controller]\ndesign = [1.0]\n", "controller.design must be a table; got [1.0]"),
    ('reference = "task"\n' + TF, 'reference must be a table; got "task"'),
    # a table where a scalar belongs
    ("[scenario.cycles]\nx = 1\n", "scenario.cycles must be a whole number; got {x = 1}"),
    ("[noise.std]\n", "noise.std must be a number; got {}"),
    ("[axes.x.controller]\n", "axes.x.controller must be one of"),
    # strings, lists of strings, iterated as if they were lists
    (
        TF + '[controller]\ninternal_model = { period = 10, harmonics = "12" }\n',
        'controller.internal_model.harmonics must be a list of whole numbers; got "12"',
    ),
    (TF.replace("a = [-1.9, 1.15, -0.225]", 'a = "-1.9"'), "plant.a must be a list of numbers"),
    (
        TF.replace("b = [1.0, -0.4, 0.03]", 'b = [1.0, "0.4"]'),
        'plant.b[1] must be a number; got "0.4"',
    ),
    (
        G + 'disturbance = { kind = "sines", amplitudes = "0.2" }\n',
        "axes.x.disturbance.amplitudes must be a list",
    ),
    # floats where whole numbers belong, booleans where numbers belong
    (
        G.replace('"nmss"', '"plugin-rc"') + "params = { lead = 2.7 }\n",
        "axes.x.params.lead must be a whole number; got 2.7",
    ),
    (G + "harmonics = 2.7\n", "axes.x.harmonics must be a whole number; got 2.7"),
    (G.replace("cycles = 2", "cycles = 2.0"), "scenario.cycles must be a whole number; got 2.0"),
    (TF.replace("steps = 10", "steps = 600.0"), "scenario.steps must be a whole number; got 600.0"),
    (
        TF.replace("steps = 10", "steps = 10\nseed = 1.5"),
        "scenario.seed must be a whole number; got 1.5",
    ),
    (TF.replace("dt = 1.0", "dt = true"), "plant.dt must be a number; got true"),
    (
        TF.replace("dt = 1.0", "dt = 1.0\ninput_delay = 1.0"),
        "plant.input_delay must be a whole number; got 1.0",
    ),
    (
        TF + "[controller]\ninternal_model = { period = 200.0 }\n",
        "controller.internal_model.period must be a whole number; got 200.0",
    ),
    (
        TF + "[controller]\ninternal_model = { period = 20, harmonics = [1, 2.0] }\n",
        "controller.internal_model.harmonics[1] must be a whole number; got 2.0",
    ),
    (
        TF + "[controller]\ninternal_model = { dc = 1 }\n",
        "controller.internal_model.dc must be true or false; got 1",
    ),
    (
        G + '[[switch]]\naxis = "x"\nat_s = true\ncontroller = "pid"\n',
        "switch[0].at_s must be a number; got true",
    ),
    (G + "[payload]\nmass_kg = false\n", "payload.mass_kg must be a number; got false"),
    # empty strings, unknown names, numbers where names belong
    (
        G.replace('"nmss"', '""'),
        "axes.x.controller must be one of nmss, nmss-paper, minimal, pid, plugin-rc, pid-ff; "
        'got ""',
    ),
    (
        TF.replace("steps = 10", 'steps = 10\naxis = ""'),
        'scenario.axis must be a name of letters, digits, - and _; got ""',
    ),
    (
        TF + '[controller]\nkind = "pid"\n',
        'controller.kind must be one of nmss, nmss-paper, minimal; got "pid"',
    ),
    (TF + "[reference]\nkind = 1\n", "reference.kind must be one of constant, task; got 1"),
    (
        TF + '[reference]\nkind = "task"\naxis = "w"\n',
        'reference.axis must be one of x, y, z; got "w"',
    ),
    (
        '[scenario]\nplant = "tf"\n',
        'scenario.plant must be one of gantry, transfer-function; got "tf"',
    ),
    ("[scenario]\ndescription = 5\n", "scenario.description must be a string; got 5"),
    (
        TF.replace("a = [-1.9, 1.15, -0.225]\nb = [1.0, -0.4, 0.03]\ndt = 1.0", 'paper = ""'),
        'plant.paper must be one of case-study-1, case-study-2; got ""',
    ),
    (
        G + '[[switch]]\naxis = "x"\nat_s = 1.0\ncontroller = ""\n',
        "switch[0].controller must be one of",
    ),
    # nan, inf, huge integers, out-of-range values
    (G + "[noise]\nstd = nan\n", "noise.std must be a finite number; got nan"),
    (G + "[task]\nconveyor_speed = inf\n", "task.conveyor_speed must be a finite number; got inf"),
    (
        TF.replace("b = [1.0, -0.4, 0.03]", "b = [1.0, -inf]"),
        "plant.b[1] must be a finite number; got -inf",
    ),
    (TF + "[controller]\nlower = nan\n", "controller.lower must be a finite number; got nan"),
    (
        G.replace("cycles = 2", "seed = 1000000000000000000000000000000"),
        "scenario.seed must be a 64-bit integer (at most 9223372036854775807 in size)",
    ),
    (
        G.replace("cycles = 2", f"cycles = {10**30}"),
        "scenario.cycles must be positive and at most 1000000",
    ),
    (
        TF.replace("steps = 10", f"steps = {10**30}"),
        "scenario.steps must be positive and at most 1000000",
    ),
    (G + f"harmonics = {10**30}\n", "axes.x.harmonics must be positive and at most 99"),
    (
        G.replace('"nmss"', '"plugin-rc"') + f"params = {{ period = {10**30} }}\n",
        "axes.x.params.period must be >= 0 and at most 1000000",
    ),
    (
        TF.replace("dt = 1.0", f"dt = 1.0\ninput_delay = {10**30}"),
        "plant.input_delay must be >= 0 and at most 100",
    ),
    (
        G + "[task]\ncycle_period = 1e300\ncontrol_dt = 1e-300\n",
        "task cycle_period / control_dt must be a whole number of samples",
    ),
    (G + "[task]\ncycle_period = 1e6\n", "at most 100000 samples per cycle"),
    (
        G + "[task]\ncycle_period = 2.005\n",
        "task.cycle_period 2.005 s must be a whole number (>= 4) of control periods",
    ),
    (
        G.replace("cycles = 2", "duration_s = 1e300"),
        "scenario.duration_s must be > 0 and at most 100000000 control periods",
    ),
    (
        TF.replace("dt = 1.0", "dt = 1e-9") + '[reference]\nkind = "task"\naxis = "x"\n',
        "plant.dt must divide the task's 2.0 s cycle",
    ),
    (
        TF.replace("dt = 1.0", "dt = 0.3") + '[reference]\nkind = "task"\naxis = "x"\n',
        "plant.dt must divide the task's 2.0 s cycle",
    ),
    (
        TF + "[controller]\nlower = 1.0\nupper = -1.0\n",
        "controller.lower must be below controller.upper",
    ),
    (
        G + 'disturbance = { kind = "sines", amplitudes = [1.0], frequencies_hz = [] }\n',
        "axes.x.disturbance must give one entry per sine",
    ),
    # controller kind options, checked against the kind at load time
    (
        G.replace('"nmss"', '"pid"') + "params = { gain = 1.0 }\n",
        "unknown key axes.x.params.gain; known: derivative_filter, feedforward, kd, ki, kp, "
        "tracking_gain",
    ),
    (
        G + "params = { harmonics = 3.0 }\n",
        "axes.x.params.harmonics must be a whole number; got 3.0",
    ),
    (
        G.replace('"nmss"', '"pid"') + 'params = { kp = "1" }\n',
        'axes.x.params.kp must be a number; got "1"',
    ),
    # exclusive and dependent keys, and the shared tables' rules from the constructors
    (
        G.replace("cycles = 2", "cycles = 2\nduration_s = 4.0"),
        "give scenario.cycles or scenario.duration_s, not both",
    ),
    (
        TF.replace("dt = 1.0", 'dt = 1.0\npaper = "case-study-2"'),
        "give plant.paper or plant.a, plant.b and plant.dt, not both",
    ),
    (TF.replace("dt = 1.0", "dt = 1.0\nb_scale = 2.0"), "plant.b_scale goes only with plant.paper"),
    (TF.replace("dt = 1.0\n", ""), "missing key plant.dt"),
    (TF.replace("b = [1.0, -0.4, 0.03]", "b = [0.0, 1.0]"), "plant: b[0] (b1) must be non-zero"),
    (TF.replace("b = [1.0, -0.4, 0.03]", "b = []"), "plant.b must hold at least 1 entry"),
    (
        TF + "[controller]\ninternal_model = { period = 10, harmonics = [5] }\n",
        "controller.internal_model: harmonic 5 must satisfy",
    ),
    (
        TF + "[controller]\ninternal_model = { harmonics = [1] }\n",
        "controller.internal_model: harmonics [1] need a period",
    ),
    (
        TF + "[controller]\ninternal_model = { dc = false }\n",
        "controller.internal_model: the internal model has no mode",
    ),
    (
        TF + "[controller]\ndesign = { input_weight = 0.0 }\n",
        "controller.design.input_weight must be positive; got 0.0",
    ),
    (
        TF + '[controller]\ninternal_model = { realization = "Modal" }\n',
        "controller.internal_model.realization must be one of companion, modal",
    ),
    # tables that belong to the other format
    (
        G + "[plant]\na = [1.0]\n",
        "unknown table [plant]; known: axes, belt, noise, payload, rig, scenario, switch, task",
    ),
    (
        TF + "[axes.x]\n",
        "unknown table [axes]; known: controller, disturbance, noise, plant, reference, scenario",
    ),
    (
        TF.replace("steps = 10", "steps = 10\ncycles = 2"),
        "unknown key scenario.cycles; known: axis, cycle_samples",
    ),
]

BAD_MODELS = [
    (
        "[plant]\n[internal_model]\n",
        "missing keys plant.a, plant.b and plant.dt (or give plant.paper)",
    ),
    (M.replace("[internal_model]\ndc = true\n", ""), "missing table [internal_model]"),
    ("plant = 'x'\n", 'plant must be a table; got "x"'),
    (M + '[design]\nstate_weight = "1"\n', 'design.state_weight must be a number; got "1"'),
    (
        M + "[design]\nobserver_input_weight = -0.1\n",
        "design.observer_input_weight must be positive",
    ),
    (M + "[design]\nstate_weight = -1.0\n", "design.state_weight must be >= 0; got -1.0"),
    (
        M.replace("dc = true", "period = 200.0"),
        "internal_model.period must be a whole number; got 200.0",
    ),
    (M.replace("dc = true", "period = 1"), "internal_model.period must be >= 2; got 1"),
    (
        M.replace("dc = true", "harmonics = 1"),
        "internal_model.harmonics must be a list of whole numbers; got 1",
    ),
    (
        M.replace("dc = true", 'harmonics = ["1"]'),
        'internal_model.harmonics[0] must be a whole number; got "1"',
    ),
    (
        M.replace("dc = true", "frequencies = [true]"),
        "internal_model.frequencies[0] must be a number; got true",
    ),
    (M.replace("dc = true", 'dc = "yes"'), 'internal_model.dc must be true or false; got "yes"'),
    (M.replace("dt = 1.0", 'dt = "1"'), 'plant.dt must be a number; got "1"'),
    (M.replace("dt = 1.0", "dt = 0"), "plant.dt must be positive; got 0"),
    (M.replace("dt = 1.0", "dt = [1.0]"), "plant.dt must be a number; got [1.0]"),
    (
        M.replace("a = [-1.9, 1.15, -0.225]", "a = [[-1.9]]"),
        "plant.a[0] must be a number; got [-1.9]",
    ),
    (
        M.replace("a = [-1.9, 1.15, -0.225]", f"a = [{', '.join(['0.1'] * 101)}]"),
        "plant.a must hold at most 100 entries",
    ),
    (M.replace("dt = 1.0", "dt = 1.0\nb_scale = 1e-3"), "plant.b_scale goes only with plant.paper"),
    (
        '[plant]\npaper = "case-study-1"\nb_scale = 0\n[internal_model]\n',
        "plant.b_scale must be non-zero; got 0",
    ),
    (
        '[plant]\npaper = "case-study-1"\nb_scale = "1e-3"\n[internal_model]\n',
        'plant.b_scale must be a number; got "1e-3"',
    ),
    (
        "[plant]\npaper = 1\n[internal_model]\n",
        "plant.paper must be one of case-study-1, case-study-2; got 1",
    ),
    ("[scenario]\ncycles = 2\n", "unknown table [scenario]; known: design, internal_model, plant"),
]


def test_there_are_many_bad_documents():
    assert len(BAD_SCENARIOS) + len(BAD_MODELS) >= 40


@pytest.mark.parametrize("text,needle", BAD_SCENARIOS, ids=[n[:50] for _, n in BAD_SCENARIOS])
def test_bad_scenarios_are_refused_with_file_key_and_rule(tmp_path, text, needle):
    path = _write(tmp_path, text, "bad.toml")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(info.value).startswith(f"{path}: ") and needle in str(info.value), str(info.value)


@pytest.mark.parametrize("text,needle", BAD_MODELS, ids=[n[:50] for _, n in BAD_MODELS])
def test_bad_model_files_are_refused_with_file_key_and_rule(tmp_path, text, needle):
    path = _write(tmp_path, text, "bad.toml")
    with pytest.raises(ModelFileError) as info:
        load_model_file(path)
    assert str(info.value).startswith(f"{path}: ") and needle in str(info.value), str(info.value)


@pytest.mark.parametrize(
    "text,needle", BAD_SCENARIOS[::6], ids=[n[:50] for _, n in BAD_SCENARIOS[::6]]
)
def test_bad_scenarios_exit_2_from_the_command_line(tmp_path, capsys, text, needle):
    path = _write(tmp_path, text, "bad.toml")
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"gantry-sim run: {path}: ") and needle in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("text,needle", BAD_MODELS[::3], ids=[n[:50] for _, n in BAD_MODELS[::3]])
def test_bad_model_files_exit_2_from_the_command_line(tmp_path, capsys, text, needle):
    path = _write(tmp_path, text, "bad.toml")
    assert main(["design", str(path)]) == 2
    out = capsys.readouterr()
    assert (
        out.out == "" and out.err.startswith(f"gantry-sim design: {path}: ") and needle in out.err
    )


# --- Files that are not small regular UTF-8 TOML files -----------------------------------------


def _special_files(tmp_path):
    (tmp_path / "dir.toml").mkdir()
    yield tmp_path / "dir.toml", "is a directory"
    if os.path.exists("/dev/zero"):
        yield Path("/dev/zero"), "is not a regular file"
        (tmp_path / "zero.toml").symlink_to("/dev/zero")
        yield tmp_path / "zero.toml", "is not a regular file"
    if hasattr(os, "mkfifo"):
        os.mkfifo(tmp_path / "fifo.toml")  # nothing writes to it: reading it would block
        yield tmp_path / "fifo.toml", "is not a regular file"
    big = tmp_path / "big.toml"
    big.write_text("[scenario]\n" + "# padding\n" * 110_000)
    yield big, "is larger than 1 MB"
    latin = tmp_path / "latin.toml"
    latin.write_bytes('[scenario]\ndescription = "Ångström"\n'.encode("latin-1"))
    yield latin, "is not UTF-8 text"
    binary = tmp_path / "binary.toml"
    binary.write_bytes(bytes(range(256)))
    yield binary, "is not UTF-8 text"
    yield _write(tmp_path, "[scenario\n", "broken.toml"), "not valid TOML"
    yield _write(tmp_path, "x = = 1\n", "broken2.toml"), "not valid TOML"
    yield _write(tmp_path, "a = 1\na = 2\n", "twice.toml"), "not valid TOML"
    yield _write(tmp_path, "seed = " + "9" * 5000 + "\n", "digits.toml"), "not valid TOML"
    yield _write(tmp_path, "a = " + "[" * 5000 + "]" * 5000 + "\n", "deep.toml"), "not valid TOML"
    yield tmp_path / "absent.toml", "no such"
    os.chmod(unreadable := _write(tmp_path, "", "unreadable.toml"), 0)
    if not os.access(unreadable, os.R_OK):  # root reads anything
        yield unreadable, "cannot be read"


def test_files_that_are_not_small_regular_utf8_toml_are_refused(tmp_path, capsys):
    seen = 0
    for path, needle in _special_files(tmp_path):
        for load, error in ((load_scenario, ScenarioError), (load_model_file, ModelFileError)):
            with pytest.raises(error) as info:
                load(path)
            assert str(info.value).startswith(f"{path}: ") and needle in str(info.value)
        assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
        assert needle in capsys.readouterr().err
        assert main(["design", str(path)]) == 2
        assert needle in capsys.readouterr().err
        seen += 1
    assert seen >= 12


def test_a_utf8_bom_is_read_past(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf[scenario]\ncycles = 4\n")
    assert load_scenario(path).cycles == 4


# --- The schema's own rules ----------------------------------------------------------------------


def test_numbers_are_never_coerced():
    assert Number().check(3, ("k",)) == 3.0 and isinstance(Number().check(3, ("k",)), float)
    for bad in ("3", True, None, [3], {"v": 3}, math.nan, 10**400):
        with pytest.raises(SchemaError, match=r"^k must be a (finite )?number; got "):
            Number().check(bad, ("k",))
    assert Whole().check(3, ("k",)) == 3
    for bad in (3.0, 2.7, "3", False):
        with pytest.raises(SchemaError, match=r"^k must be a whole number; got "):
            Whole().check(bad, ("k",))
    with pytest.raises(SchemaError, match=r"^k\[1\] must be a whole number; got 2.0$"):
        Items(Whole()).check([1, 2.0], ("k",))
    with pytest.raises(SchemaError, match=r'^k must be a list of numbers; got "12"$'):
        Items(Number()).check("12", ("k",))


def test_key_paths_and_values_are_shown_as_in_toml():
    assert key_path(("switch", 0, "at_s")) == "switch[0].at_s"
    assert key_path(("axes", "a b", "c.d")) == 'axes."a b"."c.d"'
    assert show(True) == "true" and show("12") == '"12"' and show(math.nan) == "nan"
    assert show({"x": [1, 2.5]}) == "{x = [1, 2.5]}" and show(-math.inf) == "-inf"
    assert len(show(list(range(1000)))) <= 60 and "digits" in show(10**100)


# --- The paper's printed models -----------------------------------------------------------------

CS1_A = (-1.5314, 0.9717, -0.3821, -0.0056, -0.0557, 0.0036, -0.0005)  # paper sec. 4.1
CS1_B_MM = (0.5174, -0.0108, 0.2863, 0.1053, -0.0816, 0.0081, -0.0006)
CS2 = ((-1.9, 1.15, -0.225), (1.0, -0.4, 0.03), 1.0)  # paper sec. 5


def test_each_printed_model_is_in_one_data_file():
    cs1 = tomllib.loads((PAPER_DATA / "case-study-1.toml").read_text())["plant"]
    assert (tuple(cs1["a"]), tuple(cs1["b"]), cs1["dt"]) == (CS1_A, CS1_B_MM, 0.01)
    cs2 = tomllib.loads((PAPER_DATA / "case-study-2.toml").read_text())["plant"]
    assert (tuple(cs2["a"]), tuple(cs2["b"]), cs2["dt"]) == CS2
    # No other file of the package writes the coefficients out.
    root = PAPER_DATA.parents[1]
    for path in [*root.glob("config/**/*.toml"), root / "paper" / "case_studies.py"]:
        text = path.read_text()
        assert "0.5174" not in text and "-1.5314" not in text and "1.15" not in text, path


def test_case_studies_read_the_data_files():
    from gantry_sim.paper import case_studies as cs

    assert cs.CASE_STUDY_1_A == CS1_A and cs.CASE_STUDY_1_B_MM == CS1_B_MM
    assert cs.CASE_STUDY_2_PLANT == DiscretePlant(*CS2)
    assert cs.case_study_1_plant("m").b == tuple(bi * 1e-3 for bi in CS1_B_MM)


def test_plant_tables_name_the_printed_model(tmp_path):
    from gantry_sim.paper.case_studies import CASE_STUDY_2_PLANT, case_study_1_plant

    mm, m = load_model_file("case-study-1-mm").plant, load_model_file("case-study-1-m").plant
    assert mm == case_study_1_plant("mm") and m == case_study_1_plant("m")
    assert m.b == tuple(bi * 1e-3 for bi in CS1_B_MM)  # bit for bit, as computed in Python
    assert load_model_file("case-study-2").plant == CASE_STUDY_2_PLANT
    assert load_scenario("case-study-1").plant == case_study_1_plant("mm")
    assert load_scenario("case-study-2").plant == CASE_STUDY_2_PLANT
    delayed = '[plant]\npaper = "case-study-2"\ninput_delay = 2\nb_scale = -2\n[internal_model]\n'
    plant = load_model_file(_write(tmp_path, delayed)).plant
    assert plant.input_delay == 2 and plant.b == (-2.0, 0.8, -0.06) and plant.a == CS2[0]


def test_a_model_file_naming_the_paper_designs_the_papers_controller(capsys):
    code = main(["design", "case-study-2"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and round(out["observer_gain"][0], 4) == 0.9161


# --- Random documents: an error of the file's kind or a valid object, nothing else --------------

NAMES = sorted(
    {key for doc in (GANTRY_FULL, TF_FULL, MODEL_FULL) for p, _ in _leaves(doc) for key in p
     if isinstance(key, str)}
    | {"paper", "b_scale", "duration_s", "value", "x", "y", "z", "bogus", ""}
)  # fmt: skip
WORDS = [
    *KINDS,
    *AXES,
    *("gantry", "transfer-function", "case-study-1", "case-study-2", "step", "square", "sines"),
    *("constant", "task", "modal", "companion", "identified", "reference"),
]

scalars = st.one_of(
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.sampled_from([0, 1, 2, 3, 4, 200, -1, 10**30, 2**63]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, 0.01, 1.0, 1e-3, 2.5, -2.5, 1e300]),
    st.text(st.characters(exclude_categories=("Cs",)), max_size=6),
    st.sampled_from(WORDS),
    st.dates(),
    st.times(),
)
keys = st.one_of(
    st.sampled_from(NAMES), st.text(st.characters(exclude_categories=("Cs",)), max_size=4)
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(keys, inner, max_size=5)),
    max_leaves=25,
)
TOP = ["scenario", "noise", "task", "axes", "switch", "payload", "plant", "controller",
       "reference", "disturbance", "internal_model", "design"]  # fmt: skip
documents = st.dictionaries(
    st.one_of(st.sampled_from(TOP), keys),
    st.one_of(st.dictionaries(keys, values, max_size=5), values),
    max_size=6,
)


def _mutations(base: dict):
    paths = [p for p, _ in _leaves(base)]

    @st.composite
    def mutate(draw):
        doc = copy.deepcopy(base)
        for _ in range(draw(st.integers(1, 4))):
            leaves = [p for p, _ in _leaves(doc)]
            path = draw(st.sampled_from(leaves or paths))
            action = draw(st.sampled_from(["set", "set", "delete", "add"]))
            try:
                if action == "set":
                    doc = _set(doc, path, draw(values))
                elif action == "delete":
                    doc = _set(doc, path, _DELETE)
                else:
                    doc = _set(doc, (*path, draw(keys)), draw(values))
            except (KeyError, TypeError, IndexError):
                pass  # the path is gone or no longer a table
        return doc

    return mutate()


def _valid(result) -> None:
    """A loaded object whose fields are what the runs expect."""
    if isinstance(result, ModelFile):
        assert isinstance(result.plant, DiscretePlant)
        assert isinstance(result.internal_model, InternalModel)
        assert isinstance(result.weights, Weights)
        return
    if isinstance(result, LoopScenario):
        assert isinstance(result.plant, DiscretePlant) and isinstance(result.steps, int)
        assert 1 <= result.steps <= 1_000_000 and result.limits[0] < result.limits[1]
        assert isinstance(result.internal_model, InternalModel)
        assert isinstance(result.reference, (float, np.ndarray))
        assert isinstance(result.axis, str) and result.axis
        return
    assert isinstance(result, Scenario)
    assert isinstance(result.task, TaskSpec) and isinstance(result.seed, int) and result.seed >= 0
    assert (result.cycles is None) != (result.duration_s is None)
    assert set(result.controllers) == set(AXES)
    assert all(k in KINDS or is_import_path(k) for k in result.controllers.values())
    assert all(isinstance(h, int) and 1 <= h <= 99 for h in result.harmonics.values())
    for axis, at, kind in result.switches:
        assert axis in AXES and (kind in KINDS or is_import_path(kind)) and math.isfinite(at)
    for d in result.disturbances.values():
        d(d.start_s + 0.25)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("random")


def _load_any(workdir: Path, doc: dict) -> None:
    path = _write(workdir, doc)
    for load, error in ((load_scenario, ScenarioError), (load_model_file, ModelFileError)):
        try:
            result = load(path)
        except error as exc:
            assert str(exc).startswith(f"{path}: ")
        else:
            _valid(result)


@settings(max_examples=300)
@given(doc=documents)
def test_random_documents_load_or_are_refused(workdir, doc):
    _load_any(workdir, doc)


@settings(max_examples=200)
@given(doc=st.one_of(_mutations(GANTRY_FULL), _mutations(TF_FULL), _mutations(MODEL_FULL)))
def test_mutated_documents_load_or_are_refused(workdir, doc):
    _load_any(workdir, doc)


@given(value=values)
def test_any_value_can_be_shown(value):
    assert len(show(value)) <= 60
