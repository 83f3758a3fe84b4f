"""pytest-benchmark suite of the pipeline: options, the case grid, the shared workbench.

Run from the repository root (``bench/`` is outside the default test run)::

    pytest bench/ --benchmark-disable -q                 # smoke run: every case once, checked
    pytest bench/ --benchmark-json=out.json              # the quick grid (576x324), timed
    pytest bench/ --bench-full --benchmark-json=out.json # every size of Table 4.1, 1080p, 4K
    pytest bench/ --benchmark-group-by=group,param:size  # terminal tables per stage and size
    python bench/report.py out.json                      # the thesis-style tables

Options (also as environment variables, for CI):

``--bench-full`` (``VPACCEL_BENCH_FULL=1``)
    Every size in :data:`vpaccel.bench.SIZES`; Warp CPU (one core per launch) only up to
    :data:`vpaccel.bench.WARP_CPU_MAX_MPX`. Default: 576x324 only.
``--bench-sizes`` (``VPACCEL_BENCH_SIZES``), ``--bench-backends``, ``--bench-presets``, ``--bench-stages``
    Comma-separated subsets (sizes as ``WxH``; backends of :data:`vpaccel.bench.BACKENDS`,
    default the ones present; presets ``thesis,default``; stage names with ``_`` for spaces).
``--bench-time`` (``VPACCEL_BENCH_TIME``)
    Seconds of timed rounds per case (default 0.3; at least 3 rounds, 5 for calls under
    50 ms, at most 200).

Kernels compile and warm up outside the timed region (a full ``Detector.run`` prepares
each state, then one more untimed call); CUDA cases synchronise inside it; every case
checks its product after timing. Frames are rendered corridors (``vpaccel.sim``), made on
first use, never at collection.
"""

from __future__ import annotations

import os

import pytest

from vpaccel import bench as B

QUICK_SIZES = (B.THESIS_SIZE,)


def pytest_addoption(parser):
    g = parser.getgroup("vpaccel bench")
    g.addoption("--bench-full", action="store_true", default=os.environ.get("VPACCEL_BENCH_FULL", "") == "1",
                help="every size (Table 4.1's, 576x324, 1080p, 4K); default 576x324 only")
    g.addoption("--bench-sizes", default=os.environ.get("VPACCEL_BENCH_SIZES"),
                help="comma-separated working sizes WxH (overrides --bench-full's)")
    g.addoption("--bench-backends", default=os.environ.get("VPACCEL_BENCH_BACKENDS"),
                help=f"comma-separated subset of {','.join(B.BACKENDS)} (default: those present)")
    g.addoption("--bench-presets", default=os.environ.get("VPACCEL_BENCH_PRESETS", "thesis,default"),
                help="comma-separated presets")
    g.addoption("--bench-stages", default=os.environ.get("VPACCEL_BENCH_STAGES"),
                help="comma-separated stages (underscores for spaces) and/or 'detect'")
    g.addoption("--bench-time", type=float, default=float(os.environ.get("VPACCEL_BENCH_TIME", "0.3")),
                help="seconds of timed rounds per case")


def _split(text):
    return [t.strip() for t in str(text).split(",") if t.strip()]


def _selection(config):
    opt = config.getoption
    if opt("bench_sizes"):
        sizes = _split(opt("bench_sizes"))
        for s in sizes:
            B.parse_size(s)
    else:
        sizes = list(B.SIZES) if opt("bench_full") else list(QUICK_SIZES)
    present = B.available_backends()
    if opt("bench_backends"):
        backends = _split(opt("bench_backends"))
        bad = [b for b in backends if b not in B.BACKENDS]
        if bad:
            raise pytest.UsageError(f"--bench-backends: unknown {bad}; choose from {', '.join(B.BACKENDS)}")
        backends = [b for b in backends if b in present]
    else:
        backends = present
    presets = _split(opt("bench_presets"))
    from vpaccel.stages import PRESETS

    bad = [p for p in presets if p not in PRESETS]
    if bad:
        raise pytest.UsageError(f"--bench-presets: unknown {bad}; choose from {', '.join(PRESETS)}")
    stages = None
    if opt("bench_stages"):
        stages = [s.replace("_", " ") for s in _split(opt("bench_stages"))]
        bad = [s for s in stages if s not in B.case_names()]
        if bad:
            raise pytest.UsageError(f"--bench-stages: unknown {bad}; choose from {B.case_names()}")
    return sizes, backends, presets, stages


def _id(text: str) -> str:
    return text.replace(" ", "_")


def pytest_generate_tests(metafunc):
    if not {"preset", "size", "backend", "stage"} <= set(metafunc.fixturenames):
        return
    sizes, backends, presets, stages = _selection(metafunc.config)
    want = getattr(metafunc.module, "STAGE_KIND", "stages")
    if want == "detect":
        names = [B.DETECT] if stages is None or B.DETECT in stages else []
    else:
        names = [s for s in B.case_names() if s != B.DETECT and (stages is None or s in stages)]
    cases = B.grid(sizes, backends, presets, names) if names else []
    # four parameters, so that `--benchmark-group-by=group,param:size` (or param:preset) works
    metafunc.parametrize("preset,size,backend,stage", cases, ids=["-".join(map(_id, c)) for c in cases])


@pytest.fixture(scope="session")
def workbench():
    """Frames, detectors and prepared states, shared by every benchmark of the session."""
    return B.Workbench()


@pytest.fixture(scope="session")
def machine():
    return B.machine_info()


@pytest.fixture
def run_case(benchmark, workbench, machine, request):
    """``run_case(preset, size, backend, stage)``: prepare, warm up, time, check; returns the Case."""
    budget = request.config.getoption("bench_time")

    def run(*key):
        case = workbench.case(*key)  # prepares (and compiles) outside the timed region
        benchmark.group = case.stage
        benchmark.extra_info.update(case.info)
        benchmark.extra_info["machine"] = {k: machine[k] for k in
                                           ("host", "cpu", "cpu_count", "gpu", "warp", "opencv", "commit")}
        with case.context():
            if benchmark.enabled:
                import time

                t0 = time.perf_counter()
                case.fn()  # warm-up, untimed; estimates one call
                est = time.perf_counter() - t0
                rounds = B.rounds_for(est, budget, min_rounds=5 if est < 0.05 else 3, max_rounds=200)
                benchmark.pedantic(case.fn, rounds=rounds, iterations=1, warmup_rounds=0)
            else:
                benchmark.pedantic(case.fn, rounds=1)  # --benchmark-disable: one call
            case.check()
        return case

    return run


try:  # the hook exists only with pytest-benchmark installed (the `test` extra)
    import pytest_benchmark  # noqa: F401

    def pytest_benchmark_update_machine_info(config, machine_info):
        machine_info["vpaccel"] = B.machine_info()

except ImportError:  # pragma: no cover
    pass
