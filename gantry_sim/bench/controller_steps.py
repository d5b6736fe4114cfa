"""The controllers' benchmark: each controller's per-step cost against its numpy baseline,
and the case study 2 loop against the same loop in python-control."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from controllers import (
    InternalModel,
    Limits,
    LinearController,
    minimal_controller,
    nmss_controller,
    simulate_loop,
)
from controllers.kernel import kernel_backend

from ..paper.case_studies import (
    CASE_STUDY_2_LIMITS,
    CASE_STUDY_2_PLANT,
    case_study_1_plant,
    case_study_2_disturbance,
)
from .common import best, kernels, per_step_us

__all__ = ["bench_controllers"]


def _python_control_loop(controller: LinearController, steps: int) -> Callable[[], object]:
    """The case study 2 loop built from python-control systems, the same controller inside."""
    import control as ct

    kernel = controller.kernel
    lo, hi = controller.limits.lower, controller.limits.upper

    def update(t, x, u, params):
        s = list(x)
        kernel(s, u[0] - u[1], lo, hi, False)
        return np.array(s)

    def output(t, x, u, params):
        return np.array([kernel(list(x), u[0] - u[1], lo, hi, False).applied])

    ctrl = ct.nlsys(
        update, output, inputs=["y", "r"], outputs=["u"], states=controller.state_size, dt=1
    )
    A, B, C, D = ct.ssdata(ct.tf2ss(CASE_STUDY_2_PLANT.transfer_function()))
    plant = ct.ss(A, B, C, D, dt=1, inputs=["v"], outputs=["y"])
    junction = ct.summing_junction(inputs=["u", "mu"], output="v", dt=1)
    loop = ct.interconnect([ctrl, plant, junction], inplist=["r", "mu"], outlist=["y", "u"], dt=1)
    T = np.arange(steps)
    U = np.vstack((np.ones(steps), [case_study_2_disturbance(k) for k in T]))
    return lambda: ct.input_output_response(loop, T, U)


def bench_controllers(*, steps: int = 20000, loop_steps: int = 10000, repeats: int = 5) -> dict:
    """Per-step cost of each controller and the case study 2 loop's speed-up.

    Parameters
    ----------
    steps : int
        Steps of each per-step timing (:func:`gantry_sim.bench.common.per_step_us`).
    loop_steps : int
        Sampling periods of the case study 2 loop.
    repeats : int
        Repeats of each timing, the best taken (python-control's loop: 2); the numpy
        float64 ratio is the median of ``repeats`` ratios.

    Returns
    -------
    dict
        ``controller_step_us[name]`` (this project's step, microseconds, with the step
        kernels of ``kernels``: ``"c"`` or ``"python"``,
        :func:`controllers.kernel.kernel_backend`), ``python_kernel_step_us[name]`` (the
        gantry controllers' with the generated Python kernels), ``numpy_step_us[name]``
        (baseline), ``numpy_float64_over_float_step`` with its ``_spread`` (the gantry
        NMSS's step with numpy float64 measurements over with floats),
        ``case_study_2_loop_s`` and ``case_study_2_input_output_response_s``
        (python-control, same loop, same run) and
        ``case_study_2_speedup_vs_python_control``.
    """
    x_axis = case_study_1_plant("mm")
    three = dict(period=200, harmonics=(1, 2, 3), dc=True)
    limits = Limits(-10.0, 10.0)
    cs2_dc = InternalModel(dc=True)
    controllers = {
        "nmss-exact cs1 dc+3h modal": nmss_controller(
            x_axis, InternalModel(**three, realization="modal"), limits=limits
        ),
        "nmss-exact cs1 dc+3h companion": nmss_controller(
            x_axis, InternalModel(**three), limits=limits
        ),
        "nmss-exact cs1 dc+20h modal": nmss_controller(
            x_axis,
            InternalModel(period=200, harmonics=tuple(range(1, 21)), realization="modal"),
            limits=limits,
        ),
        "minimal cs1 dc+3h modal": minimal_controller(
            x_axis, InternalModel(**three, realization="modal"), limits=limits
        ),
        "nmss-exact cs2": nmss_controller(CASE_STUDY_2_PLANT, cs2_dc, limits=CASE_STUDY_2_LIMITS),
        "nmss-paper cs2": nmss_controller(
            CASE_STUDY_2_PLANT, cs2_dc, limits=CASE_STUDY_2_LIMITS, variant="paper"
        ),
        "minimal cs2": minimal_controller(CASE_STUDY_2_PLANT, cs2_dc, limits=CASE_STUDY_2_LIMITS),
    }
    from ..design.kinds import build_controller

    gantry_kinds = ("nmss", "minimal", "pid", "plugin-rc")
    for kind in gantry_kinds:
        controllers[f"{kind} gantry x (identified model)"] = build_controller(kind, "x")
    ours, baseline = {}, {}
    for name, controller in controllers.items():
        ours[name], baseline[name] = per_step_us(controller, steps, repeats)
    # The NMSS's step with numpy float64 measurements against floats, in the same run.
    x_nmss = "nmss gantry x (identified model)"
    numpy_ratios = []
    for _ in range(repeats):
        as_numpy = per_step_us(controllers[x_nmss], steps, 1, numpy=True).step_us
        numpy_ratios.append(as_numpy / per_step_us(controllers[x_nmss], steps, 1).step_us)
    # The same gantry controllers with the generated Python kernels instead of the C
    # extension's (controllers.kernel.kernel_backend), timed the same way.
    python_kernels = {}
    with kernels("python"):
        for kind in gantry_kinds:
            name = f"{kind} gantry x (identified model)"
            c = build_controller(kind, "x")
            python_kernels[name] = per_step_us(c, steps, repeats).step_us

    # Both loops are built before the clock starts; each run starts from rest.
    c = nmss_controller(CASE_STUDY_2_PLANT, cs2_dc, limits=CASE_STUDY_2_LIMITS)

    def our_loop():
        c.reset()
        simulate_loop(
            CASE_STUDY_2_PLANT,
            c,
            steps=loop_steps,
            reference=1.0,
            disturbance=case_study_2_disturbance,
        )

    loop_s = best(our_loop, repeats)
    reference_c = nmss_controller(CASE_STUDY_2_PLANT, cs2_dc, limits=CASE_STUDY_2_LIMITS)
    ioresp_s = best(_python_control_loop(reference_c, loop_steps), 2)
    return {
        "controller_step_us": ours,
        "kernels": kernel_backend(),
        "python_kernel_step_us": python_kernels,
        "numpy_step_us": baseline,
        "numpy_float64_over_float_step": float(np.median(numpy_ratios)),
        "numpy_float64_over_float_step_spread": [min(numpy_ratios), max(numpy_ratios)],
        "case_study_2_loop_steps": loop_steps,
        "case_study_2_loop_s": loop_s,
        "case_study_2_input_output_response_s": ioresp_s,
        "case_study_2_speedup_vs_python_control": ioresp_s / loop_s,
    }
