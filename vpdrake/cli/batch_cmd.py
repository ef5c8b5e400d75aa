"""`vpdrake batch`: plan a catalogue of parts, one program folder each and summary.json; exit 1 if a part failed."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("batch", help="plan every part of a YAML catalogue (one program folder each, summary.json)")
    p.add_argument("catalogue", metavar="PARTS.yaml",
                   help="a YAML list of {workpiece: NAME|FILE, units: m|mm, pose: [x, y, z, r, p, y], "
                        "options: {views: K | coverage: C, planner, candidates, time_limit}}")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder: DIR/<part>/ and DIR/summary.json")
    p.add_argument("--ray", action="store_true",
                   help="one Ray task per part (the cluster at RAY_ADDRESS, else a local instance)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from vpdrake.cli.checks import check_output_folder
    from vpdrake.cli.escape import printable
    from vpdrake.jobs.batch import SUMMARY, check_part_folders, load_catalogue, run_batch
    from vpdrake.util.cluster import backend_for

    # Everything checked before any work (Ray started, a part planned): the catalogue, --out, each part's folder.
    entries = load_catalogue(args.catalogue)
    out = check_output_folder(Path(args.out), kind="batch")
    check_part_folders(entries, out)

    def part_done(r: dict) -> None:
        if r["ok"]:
            how = "already done, same inputs" if r.get("reused") else f"{r['seconds']:.1f} s"
            print(f"{printable(r['folder'])}: {r['views']} views, coverage {r['coverage']['reachable']:.4f} of "
                  f"reachable, cycle {r['cycle_time_s']:.1f} s ({how})", flush=True)
        else:
            print(f"{printable(r['folder'])}: failed: {printable(r['error'])}", flush=True)

    with backend_for(args.ray) as backend:
        records = run_batch(entries, out, backend=backend, part_done=part_done)
    failed = sum(not r["ok"] for r in records)
    print(f"{len(records) - failed} of {len(records)} parts planned; wrote {printable(out / SUMMARY)}")
    return 1 if failed else 0
