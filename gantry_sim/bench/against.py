"""Another version against this one: the real-time factor of ``gantry-sim run pick-and-place``
by each, in interleaved rounds."""

from __future__ import annotations

from .common import spread, this_code_environment

__all__ = ["bench_against"]


def bench_against(python: str, *, repeats: int = 5, cycles: int | None = None) -> dict:
    """The real-time factor of ``gantry-sim run pick-and-place`` (its summary's: simulated
    time over the loop's wall time) by this code and by the ``gantry-sim`` that the
    interpreter ``python`` imports (another version installed in another environment, for
    example the commit before, ``pip install`` of a worktree of it), in ``repeats``
    interleaved rounds on the same machine. The ratio this / that is per round, then its
    median and range.

    Parameters
    ----------
    python : str
        The other version's interpreter (run without this process's PYTHONPATH).
    repeats : int
        Interleaved rounds.
    cycles : int, optional
        Cycles of each run (default: the scenario's).

    Returns
    -------
    dict
        ``this_realtime_factor``, ``other_realtime_factor`` and ``ratio``, each
        ``{"median", "min", "max"}``; the ``gantry_sim`` each ``imports`` and every
        factor (``realtime_factors``).

    Raises
    ------
    subprocess.CalledProcessError
        If either interpreter cannot import ``gantry_sim`` or its run fails.
    """
    import json
    import os
    import subprocess
    import sys
    import tempfile

    env = this_code_environment()
    other_env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    extra = [] if cycles is None else ["--cycles", str(cycles)]
    factors: dict[str, list[float]] = {"this": [], "other": []}
    with tempfile.TemporaryDirectory() as tmp:
        versions = {}
        for key, exe, e in (("this", sys.executable, env), ("other", python, other_env)):
            done = subprocess.run(
                [exe, "-c", "import gantry_sim; print(gantry_sim.__file__)"],
                capture_output=True,
                text=True,
                cwd=tmp,
                env=e,
                check=True,
            )
            versions[key] = done.stdout.strip()
        for r in range(repeats):
            for key, exe, e in (("this", sys.executable, env), ("other", python, other_env)):
                out = f"{tmp}/{key}-{r}"
                argv = [exe, "-m", "gantry_sim", "run", "pick-and-place", *extra, "--out", out]
                subprocess.run(argv, check=True, capture_output=True, cwd=tmp, env=e)
                with open(f"{out}/summary.json") as f:
                    factors[key].append(json.load(f)["realtime_factor"])
    ratio = [a / b for a, b in zip(factors["this"], factors["other"], strict=True)]
    return {
        "against": python,
        "imports": versions,
        "repeats": repeats,
        "this_realtime_factor": spread(factors["this"]),
        "other_realtime_factor": spread(factors["other"]),
        "ratio": spread(ratio),
        "realtime_factors": factors,
    }
