"""The benchmark's records: what each section of a run reports, as typed dictionaries.

A run builds one :class:`Report`; ``report.write_all`` writes it to ``results.json`` (through
``json_safe``) and renders README.md and the plots from it. The records are TypedDicts, so
the report is plain JSON data whose layout is the one ``results.json`` has, and a reader
of that file reads the same keys.

Values that may be infinite or undefined are floats in a run (NaN, inf); the error figures
come as ``Errors.to_json`` writes them (None for NaN, "inf"), hence :data:`JsonFloat`.
"""

from __future__ import annotations

from typing import Any, Required, TypedDict

__all__ = [
    "Budget",
    "Cell",
    "CheckFigures",
    "CompileEntry",
    "CostGrowth",
    "CpuTiming",
    "ErrorFigures",
    "Explicit",
    "ExplicitRow",
    "Exponent",
    "Facts",
    "FloorTiming",
    "GrowthRow",
    "Health",
    "JsonFloat",
    "Machine",
    "MemoryRow",
    "OnlineCost",
    "Options",
    "PeakMemory",
    "PeerInfo",
    "Peers",
    "Reference",
    "Report",
    "Stability",
    "StabilityRow",
    "Stats",
    "Target",
    "WorkPrecisionRow",
]

JsonFloat = float | str | None
# A solver's options as the benchmark passes them (steps, tolerances, strides).
Options = dict[str, float | int | str]
# The scalar entries of a Result's stats.
Stats = dict[str, int | float | str | bool]


class CpuTiming(TypedDict, total=False):
    """CPU seconds of one setting: the median of ``runs_s`` after a warm-up (``harness.Timing``)."""

    median_s: Required[float]
    runs_s: list[float]
    warmup_s: float


class Health(TypedDict):
    """Finished, NaN-free and bounded, judged from the result itself."""

    finished: bool
    nan: bool
    bounded: bool
    max_abs_position: float | None
    bound: float
    diverged_at: float | None


class ErrorFigures(TypedDict):
    """``measures.Errors`` as JSON (NaN as None, inf as "inf")."""

    first_slip: JsonFloat
    first_slip_mismatch: int
    gross_slip: JsonFloat
    friction_rms: JsonFloat
    trajectory: JsonFloat
    energy_residual: JsonFloat
    missing_events: int
    extra_events: int
    wrong_state: JsonFloat
    creep: JsonFloat
    slip_order_equal: bool


class Figures(TypedDict, total=False):
    """What one finished measurement gives (the value an isolated cell returns)."""

    cpu: CpuTiming
    health: Health
    stats: Stats
    gross_slip_time: float | None
    energy_residual: float
    errors: ErrorFigures
    settings: dict[str, Any]


class Cell(Figures, total=False):
    """One measured setting: status "ok", "timeout", "error", "crashed" or "skipped"; its figures
    if ok, else a one-line message (and the traceback in ``detail``)."""

    label: str
    status: Required[str]
    wall_s: float
    message: str
    detail: str


class WorkPrecisionRow(Cell, total=False):
    """A cell of the work-precision study; ``series`` is its line (e.g. "stepper theta=0.5")."""

    solver: Required[str]
    series: str
    options: Options


class GrowthRow(Cell, total=False):
    """A cell of the cost-growth study: one solver on the chain refined to N per side (n ends)."""

    solver: Required[str]
    N: Required[int]
    n: Required[int]
    options: Options
    duration: float


class PeakMemory(TypedDict, total=False):
    """``harness.peak_memory``: one run's memory in a fresh interpreter, or why it has none."""

    status: Required[str]
    message: str
    tracemalloc_peak_bytes: int
    maxrss_kib: int
    baseline_maxrss_kib: int
    cpu_s: float
    samples: int


class MemoryRow(PeakMemory, total=False):
    solver: Required[str]
    N: Required[int]
    n: Required[int]


class Exponent(TypedDict, total=False):
    """Fitted slope of log CPU on log n, over ``points`` chains in ``n_range``."""

    exponent: Required[float | None]
    points: Required[int]
    n_range: list[int]


class CostGrowth(TypedDict):
    rows: list[GrowthRow]
    duration: float
    exponents: dict[str, Exponent]
    memory: list[MemoryRow]


class OnlineCost(TypedDict):
    """CPU per ``OnlineStepper.step`` call on one chain (the model node's path)."""

    n: int
    dt: float
    steps: int
    cpu_per_step_s: float
    runs_per_step_s: list[float]
    first_call_s: float
    cpu_per_ms_simulated_s: float


class CompileEntry(TypedDict, total=False):
    """numba's compile time (empty cache) and cache-load time of one kernel, or the errors."""

    compile_s: float | None
    cached_s: float | None
    backend: str
    compile_s_error: str
    cached_s_error: str


class FloorTiming(TypedDict):
    """``floor.explicit_floor_ns``: the compiled explicit step, per cantilever per step."""

    n: int
    steps: int
    median_s: float
    ns_per_cantilever_step: float
    first_call_s: float


class ExplicitRow(TypedDict, total=False):
    N: Required[int]
    n: Required[int]
    steps: Required[int]
    stepper_ns: Required[float]
    floor_ns: Required[float | None]
    ratio: float


class Explicit(TypedDict):
    """The stepper against the explicit floor, and the naive scheme through simulate."""

    rows: list[ExplicitRow]
    naive_paper_ns: float
    largest: ExplicitRow


class Facts(TypedDict, total=False):
    """What a scene is, for explaining its failures (a stability row has all but
    ``reference_events`` always)."""

    duration_s: float
    stability_limit_s: float
    omega_max: float
    reference_events: int


class StabilityRow(TypedDict):
    key: str
    stresses: str
    n: int
    facts: Facts
    reference: str
    grid_points: int
    cells: dict[str, Cell]


class Stability(TypedDict):
    rows: list[StabilityRow]
    cap_s: float
    workers: int


class PeerInfo(TypedDict, total=False):
    """A peer's version and settings, or (status "skipped") why it did not run."""

    available: bool
    status: str
    installed_now: bool
    version: str | None
    message: str
    settings: dict[str, Any]
    pin: str
    package: str


class Peers(TypedDict, total=False):
    mujoco: PeerInfo
    siconos: PeerInfo


class CheckFigures(TypedDict):
    """``verify.ReferenceCheck``: the independent confirmation of the reference."""

    segments: int
    samples: int
    max_position_deviation: float
    max_velocity_deviation: float
    max_stuck_excess: float
    max_direction_violation: float
    max_event_residual: float
    max_event_time_error: float
    cpu_s: float


class Reference(TypedDict):
    solver: str
    cpu: CpuTiming
    check: CheckFigures
    gross_slip_time: float
    first_slip_time: list[float | None]
    slip_order: list[int]
    energy_residual: float
    self_errors: ErrorFigures
    grid_points: int


class Machine(TypedDict):
    cpu_model: str
    cores_usable: int | None
    cores_total: int | None
    memory_bytes: int | None
    load_average_at_start: list[float]
    platform: str
    python: str
    versions: dict[str, str | None]
    thread_env: dict[str, str | None]
    date_utc: str


class Budget(TypedDict):
    cell_cap_s: float
    wp_budget_s: float
    mujoco_budget_s: float
    mujoco_timing_cap_s: float
    mujoco_accuracy_cap_s: float


class Target(TypedDict):
    """A target of the issue, the figure measured for it, and whether it is met."""

    target: str
    measured: str
    met: bool


class Report(TypedDict, total=False):
    """One run, section by section (``results.json``)."""

    machine: Required[Machine]
    quick: Required[bool]
    budget: Budget
    peers: Peers
    scene: dict[str, Any]
    reference: Reference
    work_precision: list[WorkPrecisionRow]
    online: dict[str, OnlineCost]
    compile: dict[str, CompileEntry]
    explicit: Explicit
    cost_growth: CostGrowth
    stability: Stability
    elapsed_wall_s: float
    elapsed_cpu_parent_s: float
    elapsed_command_wall_s: float
    targets: list[Target]
