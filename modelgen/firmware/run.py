"""The generated controller in a firmware loop, on the host and on an emulated Cortex-M4F.

``firmware_sim/app`` holds a model-agnostic firmware (``app.c``: encoder counts -> the
generated ``<name>_estimator_step`` -> ``<name>_controller_step`` -> saturated drive -> log)
over a HAL (``hal.h``). This module writes the per-model glue header ``fw_glue.h``, builds the
app with the simulated HAL (``hal_sim.c``: plant integrated with the generated
``<name>_rk4_step``, quantised encoders, held input) for the host or the Cortex-M4F (QEMU
``mps2-an386``), runs it and summarises the log.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from ..codegen.printing import c_bound
from ..codegen.render import environment, generate, parameters_mode
from ..control.estimator import EstimatorDesign, counts_per_unit, encoders
from ..files import write_file
from ..pipeline import Built
from ..resources import firmware_dir
from ..sim.simulate import Run, initial_state, off_travel, settle_time
from . import DELAY_TICKS, DELAY_TICKS_CHOICES, FIRMWARE_DURATION, NOISE_COUNTS, TARGETS, stackusage
from . import toolchain as tc

APP_DIR = firmware_dir("app")
#: the generated files the firmware links: ``<name>_<part>.c`` (``trajectory`` only for the
#: trajectory swing-up law, ``params`` only with run-time parameters)
GENERATED = ("model", "estimator", "controller", "trajectory", "params")


def generated_parts(built: Built, parameters: str | None = None) -> tuple[str, ...]:
    """The parts of :data:`GENERATED` that ``built``'s C has (``parameters``: the
    ``codegen.parameters`` mode it is generated in, None: the model's)."""
    planned = built.laws is not None and built.laws.trajectory is not None
    runtime = parameters_mode(built, parameters) == "runtime"
    has = {"trajectory": planned, "params": runtime}
    return tuple(p for p in GENERATED if has.get(p, True))


@dataclass
class FirmwareResult:
    """One firmware run: the parsed log (true state ``x``, estimate ``xhat``, input ``u``, ``mode``,
    encoder ``counts`` per tick ``t``), the summary written to JSON and the build products."""

    target: str
    t: np.ndarray
    x: np.ndarray
    xhat: np.ndarray
    u: np.ndarray
    mode: np.ndarray
    counts: np.ndarray
    summary: dict
    csv: Path
    json: Path
    build_dir: Path
    elf: Path | None = None
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True)
class GlueView:
    """What ``templates/fw_glue.h.j2`` prints, every number a C literal of the firmware's
    scalar type already (or a whole number): the model's prefixes ``p`` and ``P``, the sample
    time ``dt``, each coordinate's state index ``q_index``, each output's coordinate
    ``y_coordinate``, the encoders (``pulley_radius``, ``counts_per_rev``,
    ``counts_per_unit``), the input limits, the delay the firmware compensates, the log's
    ``csv_columns``, the simulated HAL's settings (``x0`` to ``seed``) and ``runtime``: the C
    reads a ``<name>_params`` struct (the app's calls pass its designed values)."""

    p: str
    P: str
    dt: str
    q_index: tuple[str, ...]
    y_coordinate: tuple[str, ...]
    pulley_radius: float
    counts_per_rev: int
    counts_per_unit: tuple[str, ...]
    u_min: tuple[str, ...]
    u_max: tuple[str, ...]
    compensated_ticks: int
    csv_columns: tuple[str, ...]
    x0: tuple[str, ...]
    ticks: int
    substeps: int
    noise_counts: str
    delay_ticks: int
    seed: int
    runtime: bool


def _ints(values: Iterable[int]) -> tuple[str, ...]:
    return tuple(str(int(v)) for v in values)


def _reals(values: Iterable[float], scalar: str) -> tuple[str, ...]:
    return tuple(c_bound(v, scalar) for v in values)


def csv_columns(built: Built) -> list[str]:
    """Columns of the firmware log: t, states, ``<state>_hat``, inputs, mode, ``enc_<q>``."""
    states = [str(s) for s in built.derived.states]
    return ["t", *states, *(s + "_hat" for s in states), *built.spec.inputs, "mode"] + [
        f"enc_{q}" for q in built.derived.q
    ]


def output_coordinates(built: Built) -> list[int]:
    """Per measured output, the index of the coordinate (encoder) it reads.

    Raises
    ------
    ModelError
        When an output is not a coordinate: the firmware measures encoders only.
    """
    dm = built.derived
    out: list[int] = []
    y: object
    for i, y in enumerate(dm.outputs):
        if y not in dm.q:
            raise built.spec.source.error(
                f"outputs.{i}",
                f"{y} is not a coordinate: the firmware measures the coordinates (encoders) only",
            )
        out.append(list(dm.q).index(y))
    return out


def compensated_ticks(design: EstimatorDesign, delay_ticks: int, compensate_delay: bool) -> int:
    """The delay the firmware compensates (``FW_DELAY_TICKS``): the model's
    ``control.estimator.latency`` when it sets one, else the simulated plant's delay when the
    firmware is told it."""
    if design.latency:
        return int(design.latency)
    return int(delay_ticks) if compensate_delay else 0


def glue_header(
    built: Built,
    x0: np.ndarray,
    ticks: int,
    *,
    scalar: str = "float",
    substeps: int = 10,
    noise_counts: float = NOISE_COUNTS,
    delay_ticks: int = DELAY_TICKS,
    seed: int = 1,
    compensate_delay: bool = True,
    pulley_radius: float | None = None,
    counts_per_rev: int | None = None,
    templates: Path | None = None,
    parameters: str | None = None,
) -> str:
    """``fw_glue.h``: maps ``MODEL_*`` / ``model_*`` to the model's API, encoder scales and the
    simulated HAL's settings, rendered from ``fw_glue.h.j2`` (a copy in the folder
    ``templates`` first, see :func:`modelgen.codegen.render.environment`).

    ``delay_ticks``: actuator delay of the simulated plant (0 or 1 tick); with
    ``compensate_delay`` the firmware knows it (``FW_DELAY_TICKS``): its estimator predicts with
    the input that was applied over each tick and its controller acts on the estimate predicted
    over the delay. A model that sets ``control.estimator.latency`` fixes the delay the firmware
    compensates to that (its design value), whatever the simulated plant's. ``substeps``: plant
    RK4 steps per tick; ``noise_counts``: std-dev of the encoder noise in counts.
    ``parameters``: the ``codegen.parameters`` mode of the C (None: the model's); with
    ``runtime`` the app's calls pass ``<name>_params_default``.

    Raises
    ------
    ValueError
        For a ``delay_ticks`` other than 0 or 1 or a negative or non-finite ``noise_counts``.
    ModelError
        When the model has no balance design or sample time, or an output is not a coordinate.
    """
    if delay_ticks not in DELAY_TICKS_CHOICES:
        raise ValueError(f"delay_ticks must be 0 or 1, not {delay_ticks!r}")
    if not (math.isfinite(noise_counts) and noise_counts >= 0):
        raise ValueError(f"noise_counts must be finite and >= 0, not {noise_counts!r}")

    dm, p = built.derived, built.spec.name
    design = built.estimator
    if built.design is None:
        raise built.spec.source.error("control.balance", "firmware needs a balance design")
    if design is None:
        raise built.spec.source.error("control.sample_time", "the firmware needs a sample time")
    dt = design.dt
    counts_per_rev, pulley_radius = encoders(built.spec, counts_per_rev, pulley_radius)
    cpu = counts_per_unit(built.spec, built.derived, counts_per_rev, pulley_radius)
    laws = built.laws
    assert laws is not None  # made with the design (pipeline.build_text)
    view = GlueView(
        p=p,
        P=p.upper(),
        dt=c_bound(dt, scalar),
        q_index=_ints(dm.state_index(q) for q in dm.q),
        y_coordinate=_ints(output_coordinates(built)),
        pulley_radius=pulley_radius,
        counts_per_rev=counts_per_rev,
        counts_per_unit=_reals(cpu, scalar),
        u_min=_reals(laws.u_min, scalar),
        u_max=_reals(laws.u_max, scalar),
        compensated_ticks=compensated_ticks(design, delay_ticks, compensate_delay),
        csv_columns=tuple(csv_columns(built)),
        x0=_reals(x0, scalar),
        ticks=int(ticks),
        substeps=int(substeps),
        noise_counts=c_bound(noise_counts, scalar),
        delay_ticks=int(delay_ticks),
        seed=int(seed),
        runtime=parameters_mode(built, parameters) == "runtime",
    )
    return environment(templates).get_template("fw_glue.h.j2").render(g=view)


def _build(
    built: Built,
    target: str,
    build_dir: Path,
    glue: str,
    hal: str,
    scalar: str,
    extra_files: dict[str, str] | None = None,
    extra_defines: dict[str, str] | None = None,
    templates: Path | None = None,
    parameters: str | None = None,
) -> Path | tc.ArmImage:
    """The generated C (from ``templates`` first, in the ``parameters`` mode), ``glue``,
    ``extra_files`` and the app with ``hal`` built for ``target`` in ``build_dir``: the host
    executable or the ARM image."""
    p = built.spec.name
    files = {
        **generate(built, scalar=scalar, templates=templates, parameters=parameters),
        "fw_glue.h": glue,
        **(extra_files or {}),
    }
    for fname, text in files.items():
        write_file(build_dir / fname, text, root=build_dir.parent)
    sources = [
        *(build_dir / f"{p}_{part}.c" for part in generated_parts(built, parameters)),
        APP_DIR / "app.c",
        APP_DIR / hal,
    ]
    defines = {"MODEL_HEADER": f'"{p}.h"', **(extra_defines or {})}
    if target == "host":
        return tc.build_host(
            sources, [build_dir, APP_DIR], build_dir, defines=defines, name=f"{p}_firmware"
        )
    return tc.build_arm(
        sources, [build_dir, APP_DIR], build_dir, defines=defines, name=f"{p}_firmware"
    )


def _parse(stdout: str) -> np.ndarray:
    lines = [ln for ln in stdout.splitlines() if ln and not ln[0].isalpha()]
    return np.array([[float(v) for v in ln.split(",")] for ln in lines], dtype=float)


def run_firmware(
    built: Built,
    target: str = "host",
    duration: float = FIRMWARE_DURATION,
    out_dir: str | Path = "firmware",
    x0: npt.ArrayLike | dict[str, float] | None = None,
    *,
    scalar: str = "float",
    timeout: float = 300,
    templates: Path | None = None,
    parameters: str | None = None,
    **sim: Any,
) -> FirmwareResult:
    """Build the firmware app with the simulated HAL for ``target``, run it for ``duration`` s.

    ``x0``: full state, or a dict of overrides of the ``down`` equilibrium (default: ``down``).
    ``sim``: settings of `glue_header` (substeps, noise_counts, delay_ticks, seed,
    compensate_delay, pulley_radius, counts_per_rev). ``templates``: a folder of customised
    templates, used before the shipped ones for the generated C and ``fw_glue.h``.
    ``parameters``: the ``codegen.parameters`` mode of the generated C (None: the model's).
    Writes ``<name>_firmware.csv`` and ``<name>_firmware.json`` to ``out_dir``; the build goes
    to ``out_dir/build-<target>``.

    Raises
    ------
    ValueError
        For a ``target`` not in `TARGETS`, a ``duration`` that is not positive and finite, or
        bad ``sim`` settings.
    modelgen.firmware.toolchain.ToolError
        When a tool is missing, the build fails or the firmware exits non-zero
        (`~modelgen.firmware.toolchain.ToolTimeout` when it does not finish within ``timeout`` s).
    """
    if target not in TARGETS:
        raise ValueError(f"target must be one of {', '.join(TARGETS)}, not {target!r}")
    if not (duration > 0 and math.isfinite(duration)):
        raise ValueError(f"duration must be positive and finite, not {duration!r}")
    if built.design is None:
        raise built.spec.source.error("control.balance", "firmware needs a balance design")
    p, dm = built.spec.name, built.derived
    dt = built.spec.control.sample_time or 0.01
    x0 = initial_state(built, x0) if x0 is None or isinstance(x0, dict) else np.asarray(x0, float)
    ticks = int(round(duration / dt)) + 1
    out = Path(out_dir)
    bdir = out / f"build-{target}"
    glue = glue_header(
        built, x0, ticks, scalar=scalar, templates=templates, parameters=parameters, **sim
    )
    product = _build(
        built, target, bdir, glue, "hal_sim.c", scalar, templates=templates, parameters=parameters
    )
    program = product if isinstance(product, Path) else product.elf
    start = time.perf_counter()
    res = (
        tc.run_host(program, timeout) if target == "host" else tc.run_qemu(program, timeout=timeout)
    )
    wall = time.perf_counter() - start
    if res.returncode != 0:
        raise tc.ToolError(
            f"the firmware on {target} ({program}) exited with status "
            f"{res.returncode}: {tc.first_diagnostic(res.stderr)}"
        )
    table = _parse(res.stdout)
    nx, nu, nq = dm.nx, dm.nu, dm.nq
    t, x, xhat = table[:, 0], table[:, 1 : 1 + nx], table[:, 1 + nx : 1 + 2 * nx]
    u, mode = table[:, 1 + 2 * nx : 1 + 2 * nx + nu], table[:, 1 + 2 * nx + nu].astype(int)
    counts = table[:, 2 + 2 * nx + nu : 2 + 2 * nx + nu + nq].astype(np.int64)
    names = [str(s) for s in dm.states]

    def by_name(values: Iterable[float]) -> dict[str, float]:
        return dict(zip(names, map(float, values), strict=True))

    settled = settle_time(built, Run(t, x, u, mode))
    off = off_travel(built, x)
    summary: dict = {
        "model": p,
        "target": target,
        "scalar": scalar,
        "sample_time": dt,
        "duration": float(t[-1]),
        "ticks": len(t),
        "x0": by_name(x0),
        "settled": settled is not None and not off,
        "settle_time": settled,
        "off_travel": off,
        "final_state": by_name(x[-1]),
        "max_estimate_error": by_name(np.max(np.abs(xhat - x), axis=0)),
        "wall_time_s": wall,
        "settings": sim,
        "parameters": parameters_mode(built, parameters),
    }
    elf = None
    if isinstance(product, tc.ArmImage):  # target cortex-m4f
        elf = product.elf
        parts = generated_parts(built, parameters)
        gen = [f"{p}_{part}.o" for part in parts]
        sz = product.sizes
        summary["sizes"] = {
            "generated": {k: sum(sz[o][k] for o in gen) for k in ("text", "data", "bss")},
            **{part: sz[f"{p}_{part}.o"] for part in parts},
            "app": sz["app.o"],
            "hal_sim": sz["hal_sim.o"],
            "image": sz[elf.name],
        }
        summary["stack"] = {
            root: stackusage.worst_stack(bdir, root).bytes
            for root in ("fw_control_step", f"{p}_controller_step", f"{p}_estimator_step")
        }
        bound = stackusage.worst_stack(bdir, "fw_control_step")
        summary["stack_path"] = bound.path
        summary["stack_unknown"] = sorted(bound.unknown)
    csv, js = out / f"{p}_firmware.csv", out / f"{p}_firmware.json"
    write_file(csv, res.stdout)
    write_file(js, json.dumps(summary, indent=2) + "\n")
    return FirmwareResult(target, t, x, xhat, u, mode, counts, summary, csv, js, bdir, elf)


def replay_on_host(
    built: Built,
    run: FirmwareResult,
    out_dir: str | Path,
    *,
    stepwise: bool = False,
    scalar: str = "float",
    templates: Path | None = None,
    **sim: Any,
) -> np.ndarray:
    """Run the host build of the same app on ``run``'s recorded encoder counts (``hal_replay.c``).

    ``stepwise``: each tick also starts from ``run``'s logged estimate and input of the tick
    before, so rounding differences cannot accumulate in the estimator. Returns the host's
    table per tick: t, estimate (NX), input (NU), mode. ``sim`` must hold the settings ``run``
    was made with (they fix the encoder scales and the delay the firmware compensates), and
    ``templates`` the folder it was made with, if any.
    """

    def table(
        name: str, rows: Iterable[Iterable[float]], ctype: str, n: str, lit: Callable[[float], str]
    ) -> str:
        body = ",\n".join("    " + "{" + ", ".join(map(lit, r)) + "}" for r in rows)
        return f"static const {ctype} {name}[][{n}] = {{\n{body}\n}};\n"

    data = f"#define REPLAY_TICKS {len(run.counts)}\n"
    data += table("replay_counts", run.counts, "int32_t", "MODEL_NQ", lambda v: str(int(v)))
    if stepwise:

        def lit(v: float) -> str:
            return c_bound(v, scalar)

        data += table("replay_xhat", run.xhat, "model_real", "MODEL_NX", lit)
        data += table("replay_u", run.u, "model_real", "MODEL_NU", lit)
    glue = glue_header(built, run.x[0], len(run.t), scalar=scalar, templates=templates, **sim)
    exe = _build(
        built,
        "host",
        Path(out_dir) / f"build-replay{'-stepwise' * stepwise}",
        glue,
        "hal_replay.c",
        scalar,
        {"fw_replay_data.h": data},
        {"FW_REPLAY_RESTORE": "1"} if stepwise else {},
        templates,
    )
    assert isinstance(exe, Path)  # a host build
    res = tc.run_host(exe)
    if res.returncode != 0:
        raise tc.ToolError(
            f"the replay on the host ({exe}) exited with status "
            f"{res.returncode}: {tc.first_diagnostic(res.stderr)}"
        )
    return _parse(res.stdout)
