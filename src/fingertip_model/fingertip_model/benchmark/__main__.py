"""Command line: ``python -m fingertip_model.benchmark [--quick] [--out DIR] ...``."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
_CHILD_FLAG = "FINGERTIP_BENCH_CHILD"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fingertip-bench", description=__doc__)
    p.add_argument("--quick", action="store_true", help="reduced run (few points, small N): the test's")
    p.add_argument("--out", type=Path, default=None, help="report folder (default docs/benchmarks/)")
    p.add_argument("--no-peers", action="store_true", help="leave out MuJoCo and Siconos")
    p.add_argument("--install", action="store_true",
                   help="install missing peers (MuJoCo with pip, Siconos with apt-get); without it a "
                        "missing peer is skipped and the report says why")
    p.add_argument("--no-stability", action="store_true", help="leave out the stability matrix")
    p.add_argument("--no-growth", action="store_true", help="leave out the cost-growth study")
    p.add_argument("--solvers", default=None,
                   help="comma-separated model solvers (default all: "
                        "event,stepper,naive,radau,bdf,lsoda,quasistatic)")
    return p


def main(argv: list[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    # One BLAS/numba thread, set before numpy loads: the timings are single-core figures. If
    # numpy is already loaded in this process, start afresh with the environment set.
    if os.environ.get(_CHILD_FLAG) is None and any(os.environ.get(v) != "1" for v in _THREAD_VARS):
        env = {**os.environ, _CHILD_FLAG: "1", **{v: "1" for v in _THREAD_VARS}}
        os.execve(sys.executable, [sys.executable, "-m", "fingertip_model.benchmark", *args_list], env)
    args = _parser().parse_args(args_list)

    # Only now, with the thread variables in place, may numpy (imported by these) load.
    from fingertip_model.benchmark.report import update_headline, write_all  # noqa: PLC0415
    from fingertip_model.benchmark.run import Config, default_out, run_benchmark  # noqa: PLC0415

    out = args.out or default_out()
    solvers = tuple(s.strip() for s in args.solvers.split(",")) if args.solvers else Config.solvers
    t0 = time.perf_counter()

    def log(msg: str) -> None:
        print(f"[{time.perf_counter() - t0:7.1f} s] {msg}", flush=True)

    cfg = Config(quick=args.quick, peers=not args.no_peers, stability=not args.no_stability,
                 growth=not args.no_growth, log=log, solvers=solvers, install=args.install)
    report = run_benchmark(cfg)
    report["elapsed_command_wall_s"] = time.perf_counter() - t0
    command = "python -m fingertip_model.benchmark " + " ".join(args_list)
    files = write_all(report, out, command.strip())
    log(f"wrote {', '.join(files)} to {out}")
    if out == default_out():
        # The committed report: its targets table also goes into the package README.
        readme = Path(__file__).resolve().parents[2] / "README.md"
        if readme.is_file() and update_headline(readme, report):
            log(f"updated the headline table in {readme}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
