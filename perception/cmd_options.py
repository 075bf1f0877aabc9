"""The estimator options every subcommand that runs an estimator shares (`perceive`, `eval-pose`,
`ground`, `run`): their argparse types and checks, the estimator they name, Warp's messages kept
off stdout, the input notes, and the progress bar (`run_estimator`). `perception.commands`
re-exports the public names; heavy modules load inside the functions."""

from __future__ import annotations

import argparse
import re
import sys
import threading
import warnings
from collections.abc import Iterator
from contextlib import contextmanager

FOCAL_PX = 140.0  # FilterParams.focal: the likelihood's target focal length [px] (kept in step by a test)


MAX_PARTICLES = 20000  # bounds the memory one estimate asks for (the defaults are 40-625)
MAX_ITERATIONS = 100000
MAX_SYNTHETIC = 1000  # synthetic scenes one eval-pose makes


def int_in(lo: int, hi: int | None = None):
    """The argparse type of an integer option in lo..hi (no upper bound if hi is None)."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if v < lo or (hi is not None and v > hi):
            raise argparse.ArgumentTypeError(
                f"must be at least {lo}, got {v}" if hi is None else f"must be in {lo}..{hi}, got {v}"
            )
        return v

    parse.__name__ = f"integer >= {lo}" if hi is None else f"integer in {lo}..{hi}"
    return parse


non_negative_int = int_in(0)
"""The argparse type of every `--seed` (numpy's default_rng takes no negative seed) and every count
that may be 0: anything else is a one-line usage error (exit 2)."""

_DEVICE = re.compile(r"cpu|cuda(:[0-9]+)?")


def check_device(name: str) -> None:
    """An UnknownChoiceError (exit 11) unless `name` is a Warp device name (cpu, cuda, cuda:N);
    checked before any frame is read or Warp starts, so a typo prints one line and nothing else."""
    from goalscene.domain.errors import UnknownChoiceError

    if not _DEVICE.fullmatch(name):
        raise UnknownChoiceError(f"unknown device {name!r}; valid: cpu, cuda, cuda:N")


def check_unique_objects(names) -> None:
    """A UsageError (exit 2) if `--objects` names an object more than once."""
    from goalscene.domain.errors import UsageError

    repeated = sorted({n for n in names or () if list(names).count(n) > 1})
    if repeated:
        raise UsageError(f"--objects names {', '.join(repeated)} more than once")


def check_device_present(name: str) -> None:
    """An UnknownChoiceError (exit 11) if `name` is a CUDA device this machine does not have (no
    driver, or fewer devices), naming the devices there are; starts Warp."""
    from goalscene.domain.errors import UnknownChoiceError

    if not name.startswith("cuda"):
        return
    import warp as wp

    count = wp.get_cuda_device_count() if wp.is_cuda_available() else 0
    index = int(name.partition(":")[2] or 0)
    if index >= count:
        there = ", ".join(["cpu"] + [f"cuda:{i}" for i in range(count)])
        raise UnknownChoiceError(f"device {name!r} is not on this machine; valid here: {there}")


def _resolution(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0 < v <= 1:
        raise argparse.ArgumentTypeError(f"must be in (0, 1], got {v}")
    return v


def _budget(text: str) -> float:
    from goalscene.perception.filter.budget import MAX_BUDGET

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not 0 < v <= MAX_BUDGET:  # nan and inf fail here too
        raise argparse.ArgumentTypeError(f"must be a number of seconds in (0, {MAX_BUDGET:.0f}], got {text}")
    return v


def add_estimator_options(p: argparse.ArgumentParser) -> None:
    """--estimator, --device, --particles, --iterations, --resolution, --budget, --seed, --quiet;
    every budget is checked here, so a nonsensical one is a one-line usage error (exit 2)."""
    p.add_argument(
        "--estimator", default="particle-filter", help="perception plugin (entry point group goalscene.perception)"
    )
    p.add_argument("--device", default="cpu", help="Warp device for the likelihood: cpu, cuda, cuda:0")
    p.add_argument(
        "--particles",
        type=int_in(2, MAX_PARTICLES),
        default=None,
        metavar="N",
        help=f"particles, 2..{MAX_PARTICLES} (default: the device's, FilterParams.for_device: 40 on the CPU, 100 on CUDA; run: 50)",
    )
    p.add_argument(
        "--iterations",
        type=int_in(1, MAX_ITERATIONS),
        default=None,
        metavar="N",
        help=f"filter iterations, 1..{MAX_ITERATIONS} (default: the device's: 30 on the CPU, 60 on CUDA; run: 40)",
    )
    p.add_argument(
        "--resolution",
        type=_resolution,
        default=None,
        metavar="SCALE",
        help="likelihood image scale of the frame's, in (0, 1] (default: depends on the focal length: the "
        f"block size that brings it nearest {FOCAL_PX:.0f} px, e.g. 1/8 for YCB-Video's 1066 px, "
        "1/4 for a 570 px PrimeSense)",
    )
    p.add_argument(
        "--budget",
        type=_budget,
        default=None,
        metavar="SECONDS",
        help="time budget of each estimate [s], set-up included, at most 86400 (default: none): an anytime "
        "estimate, the best whole-scene hypothesis found when it is spent (the filter stops at its next "
        "check and starts no global move it predicts to end past it); the output says whether and in "
        "which stage it cut the estimate (perceive's JSON: budget.cut); exit 16 if it is spent before "
        "every object has been placed once",
    )
    p.add_argument(
        "--seed",
        type=non_negative_int,
        default=0,
        help="seed of the estimator's random generator (numpy default_rng): the same seed, frame and "
        "device give the same estimate (default 0)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar and no Warp messages")


def estimator_from_args(args):
    """The estimator the options of `add_estimator_options` name (Warp's messages sent to stderr,
    or silenced with --quiet, before Warp starts)."""
    from goalscene.perception.plugin import load_estimator

    check_device(args.device)
    configure_warp(args.quiet)
    if args.estimator == "particle-filter":
        check_device_present(args.device)
    budget = getattr(args, "budget", None)
    opts = {"particles": args.particles, "iterations": args.iterations, "resolution": args.resolution, "budget": budget}
    if args.estimator == "particle-filter":
        return load_estimator(args.estimator, device=args.device, **{k: v for k, v in opts.items() if v is not None})
    if budget is not None:
        print(f"goalscene: note: --budget is the particle filter's; {args.estimator} ignores it", file=sys.stderr)
    return load_estimator(args.estimator, device=args.device)


def budget_cut(est) -> str:
    """The stage the time budget cut in `est`'s last estimate ("" if none, or not a filter's)."""
    return str(getattr(getattr(est, "last_result", None), "cut", "") or "")


class _StderrLogger:
    """Warp's logger with its info (start-up banner, module loads) on stderr, not stdout."""

    def debug(self, message: str) -> None:
        print(message, file=sys.stderr)

    info = debug

    def warning(self, message: str, category=None, stacklevel: int = 1) -> None:
        warnings.warn(message, category, stacklevel=stacklevel + 1)

    def error(self, message: str) -> None:
        print(f"Warp Error: {message}", file=sys.stderr)


def configure_warp(quiet: bool) -> None:
    """Keep stdout for results: Warp's banner and module lines go to stderr, or nowhere with
    `quiet` (then Warp starts here, its native library's start-up warnings, such as "no CUDA
    driver" on a CPU machine, held back too). A no-op without Warp; call before Warp starts."""
    try:
        import warp as wp
    except ImportError:
        return
    if hasattr(wp, "set_logger"):
        wp.set_logger(_StderrLogger())
        wp.config.log_level = wp.LOG_WARNING if quiet else wp.LOG_INFO
    else:  # older Warp prints to stdout: silence it
        wp.config.quiet = True  # type: ignore[attr-defined]
    if quiet:
        with _native_stderr_silenced():
            wp.init()


@contextmanager
def _native_stderr_silenced() -> Iterator[None]:
    """File descriptor 2 pointed at /dev/null (what a C library prints there is dropped)."""
    import os

    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


@contextmanager
def data_notes() -> Iterator[None]:
    """Notes about the input (`frame_fields.DataNote`: rounded rotations projected onto SO(3), a
    depth image of a size its dataset's camera files do not give) as one line each on stderr:
    ``goalscene: note: ...``."""
    from goalscene.perception.frame_fields import DataNote

    with warnings.catch_warnings():
        shown = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None):
            if issubclass(category, DataNote):
                print(f"goalscene: note: {message}", file=sys.stderr)
            else:
                shown(message, category, filename, lineno, file, line)

        warnings.showwarning = show
        yield


def run_estimator(est, frame, names, seed: int, quiet: bool, label: str = "", position: int = 0):
    """`est.estimate` with a tqdm bar on stderr. The bar follows the estimator's progress calls
    (`plugin.Progress`: done, total, score, and the stage where the estimator names it; the particle
    filter counts every stage, and with a budget runs against the clock); for an estimator that
    counts its iterations only, once they are done the bar says the estimate is being finished and
    that the time left is unknown. Its clock keeps running until the estimate returns, so no stage
    passes silently."""
    import numpy as np
    from tqdm import tqdm

    # smoothing 0: the time left is the elapsed time extrapolated over done / total, which the
    # filter keeps in step with its seconds (iteration-equivalents costed by measured time)
    bar = tqdm(
        total=1, desc=label or "perceive", file=sys.stderr, disable=quiet, leave=False, position=position, smoothing=0
    )
    bar.set_postfix_str("set-up", refresh=False)
    lock, stop = threading.Lock(), threading.Event()

    def progress(i, n, score, *, stage: str = ""):
        with lock:
            bar.total, bar.n = n, i
            finishing = i >= n and not stage  # an estimator that counts no work after its iterations
            note = stage or ("finishing (moves, refinement)" if finishing else "")
            if finishing:  # tqdm would claim 00:00 left: say that it is not known
                bar.bar_format = "{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}, time left unknown{postfix}]"
            bar.set_postfix_str(f"score={score:.1f}" + (f", {note}" if note else ""), refresh=False)
            bar.refresh()

    def tick() -> None:  # the elapsed time stays honest while a stage makes no progress calls
        while not stop.wait(1.0):
            with lock:
                bar.refresh()

    ticker = threading.Thread(target=tick, daemon=True)
    if not quiet:
        ticker.start()
    try:
        return est.estimate(frame, names, np.random.default_rng(seed), progress=progress)
    finally:
        stop.set()
        if not quiet:
            ticker.join()
        bar.close()
