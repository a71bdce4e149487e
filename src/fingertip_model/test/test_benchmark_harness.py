"""The benchmark harness: error measures behave, and a reduced run writes a well-formed report."""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
from fingertip_model.benchmark import harness, peers
from fingertip_model.benchmark.floor import _explicit_steps
from fingertip_model.benchmark.measures import (
    _creep,
    _slip_order_equal,
    compare,
    default_grid,
    stick_slip_events,
)
from fingertip_model.benchmark.report import HEADLINE_END, HEADLINE_START, targets, update_headline, write_all
from fingertip_model.benchmark.run import Config, health, run_benchmark
from fingertip_model.benchmark.scenes import paper_scene, stability_scenes
from fingertip_model.chain import Chain
from fingertip_model.result import Result, _Linear
from fingertip_model.solvers.naive import stability_limit

from fingertip_model import simulate


@pytest.fixture(scope="module")
def reference() -> Result:
    return simulate(paper_scene().replace(duration=0.6), solver="event")


def _shifted(result: Result, dt: float) -> Result:
    """The same result with every time and first-slip time moved by dt (an exact, known error)."""
    return dataclasses.replace(result, time=result.time + dt, first_slip_time=result.first_slip_time + dt,
                               gross_slip_time=result.gross_slip_time + dt, sampler=None)


def test_reference_against_itself_is_zero(reference: Result) -> None:
    e = compare(reference, reference)
    assert e.first_slip == 0.0 and e.gross_slip == 0.0
    assert e.friction_rms == 0.0 and e.trajectory == 0.0 and e.creep == 0.0
    assert e.missing_events == 0 and e.extra_events == 0 and e.wrong_state == 0.0
    assert e.slip_order_equal
    assert e.energy_residual < 1e-12


def test_first_slip_error_has_the_size_of_the_perturbation(reference: Result) -> None:
    shift = 2.5e-4
    e = compare(_shifted(reference, shift), reference)
    assert e.first_slip == pytest.approx(shift, rel=1e-9)
    assert e.first_slip_mismatch == 0
    assert e.slip_order_equal


def test_perturbed_trajectory_gives_error_of_that_size(reference: Result) -> None:
    eps = 1e-3
    scale = float(np.max(np.abs(reference.position)))
    bumped = dataclasses.replace(reference, position=reference.position + eps * scale, sampler=None)
    e = compare(bumped, reference, default_grid(float(reference.time[-1]), 301))
    assert e.trajectory == pytest.approx(eps, rel=1e-6)
    # A uniform offset moves held ends by nothing: creep stays 0.
    assert e.creep == pytest.approx(0.0, abs=1e-15)


def test_missing_event_is_counted(reference: Result) -> None:
    events = stick_slip_events(reference.time, reference.stuck)
    assert events, "the reference scene has stick/slip transitions"
    end = events[0][0]
    # Hold that end stuck for the whole run: its slip event (and any later ones) disappear.
    stuck = reference.stuck.copy()
    stuck[:, end] = True
    first = reference.first_slip_time.copy()
    first[end] = math.nan
    broken = dataclasses.replace(reference, stuck=stuck, first_slip_time=first, sampler=None)
    e = compare(broken, reference)
    per_end = [ev for ev in events if ev[0] == end]
    assert e.missing_events == len(per_end)
    assert e.extra_events == 0
    assert e.first_slip_mismatch == 1
    assert e.wrong_state > 0.0
    assert not e.slip_order_equal


def test_blow_up_is_seen_as_a_failure() -> None:
    scene = paper_scene().replace(duration=0.05)
    limit = stability_limit(Chain.from_scene(scene))
    result = simulate(scene, solver="naive", dt=2.0 * limit)
    h = health(result, scene)
    assert not (h["finished"] and h["bounded"] and not h["nan"])


def test_isolated_reports_timeout_and_error() -> None:
    slow = harness.isolated(lambda: time.sleep(5), 0.5)
    assert slow.status == "timeout" and "timed out after 0.5 s" in slow.message

    def boom() -> None:
        raise ValueError("bad value 3")

    bad = harness.isolated(boom, 5.0)
    assert bad.status == "error" and "bad value 3" in bad.message
    good = harness.isolated(lambda: 41 + 1, 5.0)
    assert good.status == "ok" and good.value == 42


def test_explicit_floor_is_the_semi_implicit_euler_step() -> None:
    # The floor's one pass (old displacements carried in registers) must be the two-loop
    # scheme, forces from the old displacements then the displacements from the new velocities:
    # a cheaper kernel that computed something else would make the ratio a lie.
    rng = np.random.default_rng(3)
    n, dt, ks, sd = 7, 1e-4, 600.0, 2e-3
    m, kb, lim = rng.uniform(1e-5, 1e-4, n), rng.uniform(1, 3, n), rng.uniform(0, 1e-2, n)
    u0, v0 = rng.normal(0, 1e-5, n), rng.normal(0, 1e-3, n)
    u, v = u0.copy(), v0.copy()
    _explicit_steps(u, v, dt / m, kb, ks, lim, dt, 0.0, sd, 40)
    ur, vr, s = u0.copy(), v0.copy(), 0.0
    for _ in range(40):
        s += dt * sd
        lap = np.zeros(n)
        lap[1:] += ur[:-1] - ur[1:]
        lap[:-1] += ur[1:] - ur[:-1]
        f = kb * (s - ur) + ks * lap - lim * np.sign(vr)
        vr = vr + f * (dt / m)
        ur = ur + dt * vr
    np.testing.assert_allclose(v, vr, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(u, ur, rtol=1e-12, atol=1e-20)


def test_slip_order_and_creep_match_their_pairwise_definitions() -> None:
    # The measures run in O(n log n) and vectorised so that n = 20001 fits a cell's cap; here
    # they must equal the definitions written out pair by pair and run by run.
    def order_pairwise(ref: np.ndarray, test: np.ndarray, window: float) -> bool:
        if not np.array_equal(np.isfinite(ref), np.isfinite(test)):
            return False
        keep = np.isfinite(ref)
        r, t = ref[keep], test[keep]
        return not any(abs(r[i] - r[j]) > window and np.sign(r[i] - r[j]) != np.sign(t[i] - t[j])
                       for i in range(r.size) for j in range(r.size))

    def creep_by_runs(held: np.ndarray, position: np.ndarray) -> float:
        worst = 0.0
        for k in range(held.shape[1]):
            t = 0
            while t < held.shape[0]:
                if not held[t, k]:
                    t += 1
                    continue
                end = t
                while end < held.shape[0] and held[end, k]:
                    end += 1
                inner = position[t + 1:end - 1, k]  # a run without its first and last point
                if inner.size >= 2:
                    worst = max(worst, float(inner.max() - inner.min()))
                t = end
        return worst

    rng = np.random.default_rng(7)
    outcomes = set()
    for trial in range(600):
        n = int(rng.integers(0, 10))
        if trial % 2:
            # A fixed-step run's first slips lie on its steps and the window is a few steps:
            # pairs exactly one window apart, where only the rounded difference decides.
            dt = float(rng.choice([1e-3, 1e-4, 1e-5]))
            ref = (rng.integers(0, 20, n) + 1) * dt
            test = ref + rng.integers(-3, 4, n) * dt
            window = 3 * dt
        else:
            ref = np.round(rng.uniform(0, 1, n), 1)
            test = ref + rng.normal(0, 0.05, n)
            window = float(rng.choice([0.0, 0.05, 0.15]))
        if n and trial % 7 == 0:
            ref[0] = test[0] = np.nan
        want = order_pairwise(ref, test, window)
        assert _slip_order_equal(ref, test, window) == want
        outcomes.add(want)
        held = rng.uniform(size=(int(rng.integers(1, 25)), 4)) < 0.8
        position = rng.normal(size=held.shape)
        assert _creep(held, position) == creep_by_runs(held, position)
    assert outcomes == {True, False}


def test_sample_of_a_recorded_run_is_np_interp_column_by_column() -> None:
    result = simulate(paper_scene().replace(duration=0.3), solver="stepper", dt=1e-3, record_every=7)
    rng = np.random.default_rng(2)
    times = np.concatenate([rng.uniform(-0.01, 0.31, 200), result.time[::5]])
    sampled = result.sample(times)
    for field in ("position", "velocity", "friction"):
        want = np.stack([np.interp(times, result.time, col) for col in getattr(result, field).T], axis=1)
        np.testing.assert_array_equal(getattr(sampled, field), want)
    np.testing.assert_array_equal(sampled.base_position, np.interp(times, result.time, result.base_position))
    # Sample times repeated (also the first and the last), NaN times, a single sample.
    for _ in range(300):
        xp = np.sort(np.round(rng.uniform(0, 1, int(rng.integers(1, 10))), 1))
        x = np.concatenate([np.round(rng.uniform(-0.2, 1.2, 20), 1), rng.uniform(-0.2, 1.2, 10),
                            xp, [np.nan]])
        values = rng.normal(size=(xp.size, 3))
        want = np.stack([np.interp(x, xp, col) for col in values.T], axis=1)
        np.testing.assert_array_equal(_Linear(xp, x)(values), want)


def test_time_cpu_is_a_median_of_the_runs() -> None:
    timing, value = harness.time_cpu(lambda: sum(range(10000)), repeats=3, budget_s=5.0)
    assert value == sum(range(10000))
    assert len(timing.runs) == 3 and timing.median == sorted(timing.runs)[1]


def test_stability_scenes_are_valid_and_cover_the_issue() -> None:
    keys = {b.key for b in stability_scenes(include_large=False)}
    for needed in ("stiffness_1e0", "stiffness_1e8", "mass_1e-09", "massless", "mu_0", "mu_huge",
                   "depth_tiny", "depth_r", "speed_100x", "speed_1000x", "stick_slip", "overdamped"):
        assert needed in keys
    tiny = next(b for b in stability_scenes(include_large=False) if b.key == "depth_tiny")
    assert Chain.from_scene(tiny.scene).n == 1


@pytest.mark.slow
def test_reduced_benchmark_writes_a_well_formed_report(tmp_path: Path) -> None:
    cfg = Config(quick=True, peers=False, stability=True, growth=True, log=lambda _m: None)
    report = run_benchmark(cfg)
    files = write_all(report, tmp_path, "python -m fingertip_model.benchmark --quick")
    for name in ("results.json", "README.md", "work_precision_first_slip.png"):
        assert name in files and (tmp_path / name).stat().st_size > 0
    data = json.loads((tmp_path / "results.json").read_text(encoding="utf-8"))
    assert data["reference"]["check"]["max_position_deviation"] < 1e-9
    for row in data["work_precision"]:
        assert row["status"] in ("ok", "timeout", "error", "skipped", "crashed")
        if row["status"] == "ok":
            assert row["cpu"]["median_s"] > 0.0
            assert set(row["errors"]) >= {"first_slip", "gross_slip", "friction_rms", "energy_residual",
                                          "missing_events", "extra_events", "wrong_state", "creep"}
    solvers = {r["solver"] for r in data["work_precision"]}
    assert {"event", "stepper"} <= solvers
    targets = {t["target"]: t for t in data["targets"]}
    # Without peers there is no MuJoCo figure: that target cannot be met, and says why.
    mujoco = targets["online stepper >= 10x faster than MuJoCo at trajectory error 1e-6"]
    assert mujoco["met"] is False and "MuJoCo: no finished run" in mujoco["measured"]
    # The quick run's large chain is N = 50: the N = 1000 and N = 10^4 targets are not met by it,
    # whatever its figures.
    big = targets["stepper: N = 1000, 1 ms simulated in < 200 us CPU"]
    assert big["met"] is False and "(N_50, n = 101)" in big["measured"]
    memory = targets["memory linear in N; N = 10^4 under 100 MB"]
    assert memory["met"] is False and "N = 50 (n = 101)" in memory["measured"]
    # The stepper passes both quick stability scenes at its default step.
    stability = targets["online stepper has no failing cell at its default step"]
    assert stability["met"] is True and stability["measured"] == "failing: none (of 2 scenes)"
    readme = (tmp_path / "README.md").read_text(encoding="utf-8")
    assert "## Stability matrix" in readme and "## Targets of the issue" in readme
    assert "| online stepper has no failing cell at its default step | failing: none (of 2 scenes) | met |" \
        in readme


def _ok_cell(solver: str, cpu: float, first_slip: float, **extra: object) -> dict[str, object]:
    errors = {"first_slip": first_slip, "first_slip_mismatch": 0, "gross_slip": first_slip,
              "friction_rms": 0.0, "trajectory": 0.0, "energy_residual": 0.0, "missing_events": 0,
              "extra_events": 0, "wrong_state": 0.0, "creep": 0.0, "slip_order_equal": True}
    return {"solver": solver, "label": f"{solver} cell", "status": "ok", "cpu": {"median_s": cpu},
            "errors": errors, "health": {"finished": True, "nan": False, "bounded": True}, **extra}


def test_targets_are_met_or_not_by_the_figures_given() -> None:
    def report(radau_cpu: float, stepper_health: dict[str, bool]) -> dict[str, object]:
        stepper = _ok_cell("stepper", 0.003, 1e-3)
        stepper["health"] = stepper_health
        return {"machine": {}, "quick": True,
                "reference": {"check": {"max_event_time_error": 1e-13}},
                "work_precision": [_ok_cell("event", 0.01, 0.0), _ok_cell("radau", radau_cpu, 1e-4),
                                   _ok_cell("bdf", 0.5, 1e-3)],
                "stability": {"rows": [
                    {"key": "paper", "cells": {"stepper": stepper}},
                    {"key": "mu_0", "cells": {"stepper": _ok_cell("stepper", 0.003, 0.0)}}]}}

    ok = {t["target"]: t for t in targets(report(2.0, {"finished": True, "nan": False, "bounded": True}))}
    event = ok["event-driven >= 100x faster than scipy solve_ivp at equal first-slip error, and reaches "
               "errors scipy cannot"]
    # Judged at scipy's most accurate run (radau, 200x), not at its fastest (bdf, 50x).
    assert event["met"] is True
    assert "radau cell, first-slip error 0.0001 s in 2 s: 200x there" in event["measured"]
    stability = ok["online stepper has no failing cell at its default step"]
    assert stability["met"] is True and stability["measured"] == "failing: none (of 2 scenes)"

    bad = {t["target"]: t for t in targets(report(0.5, {"finished": True, "nan": True, "bounded": True}))}
    assert bad["event-driven >= 100x faster than scipy solve_ivp at equal first-slip error, and reaches "
               "errors scipy cannot"]["met"] is False
    stability = bad["online stepper has no failing cell at its default step"]
    assert stability["met"] is False and stability["measured"] == "failing: paper (of 2 scenes)"


def test_headline_goes_between_the_markers_only(tmp_path: Path) -> None:
    report = {"machine": {"date_utc": "2026-01-01T00:00:00Z", "cpu_model": "cpu", "cores_usable": 2},
              "targets": [{"target": "t1", "measured": "1.5x", "met": False}]}
    readme = tmp_path / "README.md"
    readme.write_text(f"before\n{HEADLINE_START}\nstale | table\n{HEADLINE_END}\nafter\n", encoding="utf-8")
    assert update_headline(readme, report)
    text = readme.read_text(encoding="utf-8")
    assert text.startswith("before\n") and text.endswith(f"{HEADLINE_END}\nafter\n")
    assert "stale" not in text and "| t1 | 1.5x | **not met** |" in text
    plain = tmp_path / "PLAIN.md"
    plain.write_text("no markers here\n", encoding="utf-8")
    assert not update_headline(plain, report)
    assert plain.read_text(encoding="utf-8") == "no markers here\n"


def test_missing_peers_are_skipped_with_the_reason_and_nothing_is_installed(
        monkeypatch: pytest.MonkeyPatch) -> None:
    def no_subprocess(*args: object, **kwargs: object) -> None:
        raise AssertionError(f"prepare_peers ran {args!r} without install=True")

    monkeypatch.setattr(peers.subprocess, "run", no_subprocess)
    monkeypatch.setattr(peers, "mujoco_version", lambda: None)
    reason = "/usr/bin/python3: No module named 'siconos'"
    monkeypatch.setattr(peers, "siconos_status", lambda: (False, reason))
    info = peers.prepare_peers(install=False, log=lambda _m: None)
    mj, sc = info["mujoco"], info["siconos"]
    assert mj["status"] == sc["status"] == "skipped" and not mj["available"] and not sc["available"]
    assert not mj["installed_now"] and not sc["installed_now"]
    assert mj["message"] == f"not installed ({peers.MUJOCO_PIN}; the benchmark installs it with --install)"
    assert sc["message"] == (f"not installed ({reason}; the benchmark installs python3-siconos with "
                             "apt-get with --install)")
