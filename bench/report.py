#!/usr/bin/env python
"""pytest-benchmark JSON -> the thesis-style tables in Markdown.

Usage::

    pytest bench/ --benchmark-json=out.json [--bench-full]
    python bench/report.py out.json [more.json ...] [--out out.md] [--sizes 576x324,1920x1080]
                           [--title "..."] [--command "..."] [--note "..."]

Tables (:func:`vpaccel.bench.report_markdown`): per stage at each working size, each
backend's median and its speed-up against OpenCV on one thread (the thesis's baseline) and
on all threads, with the thesis's Table 7.1 beside ours at 576x324; the update rate (Hz)
by resolution beside Table 4.1; the safe corridor speed of eq. 5.1 for the measured frame
times. Several JSON files (say, one CUDA run and one CPU run of the same machine) merge;
a case measured twice keeps the later file's numbers. The machine facts come from the
first file.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from vpaccel import bench as B


def load(paths):
    merged, machine = {}, {}
    for p in paths:
        with open(p) as f:
            data = json.load(f)
        recs, m = B.records_from_pytest_json(data)
        if not recs:
            print(f"report: {p} holds no vpaccel benchmarks (was it run with --benchmark-disable?)", file=sys.stderr)
        machine = machine or m
        for r in recs:
            merged[(r.preset, r.size, r.backend, r.stage)] = r
    return list(merged.values()), machine


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("json", nargs="+", help="pytest-benchmark JSON file(s)")
    ap.add_argument("--out", default=None, help="write the Markdown here (default: stdout)")
    ap.add_argument("--sizes", default=None, help="comma-separated sizes for the per-stage tables (default: all)")
    ap.add_argument("--title", default=None, help="heading (default: from the machine)")
    ap.add_argument("--command", default=None, help="the command that made the JSON, quoted in the report")
    ap.add_argument("--note", action="append", default=[], help="a line to add under the machine facts")
    args = ap.parse_args(argv)
    for p in args.json:
        if not Path(p).is_file():
            print(f"report: `json` file {p!r} does not exist", file=sys.stderr)
            return 2
    records, machine = load(args.json)
    if not records:
        print("report: no timed vpaccel benchmarks in the input", file=sys.stderr)
        return 1
    title = args.title
    if title is None:
        gpu = machine.get("gpu", "none")
        title = f"vpaccel benchmarks: {machine.get('cpu', '?')}" + ("" if gpu == "none" else f", {gpu.split(' (')[0]}")
        if machine.get("date"):
            title += f", {str(machine['date'])[:10]}"
    sizes = [s.strip() for s in args.sizes.split(",")] if args.sizes else None
    md = B.report_markdown(records, machine, title=title, command=args.command, sizes=sizes, notes=args.note)
    if args.out:
        Path(args.out).write_text(md)
        print(f"wrote {args.out}", file=sys.stderr)
    else:
        sys.stdout.write(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
