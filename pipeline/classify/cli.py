"""Grid search of the hand-state classifiers (CNN, LRCN) with 2-fold CV on Dask; tables, models."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from pipeline.classify.grid import FAMILIES, load_classifier_profile, select_configs
from pipeline.classify.models import paper_columns, weight_count
from pipeline.classify.search import LOCAL, dask_client
from pipeline.errors import UserError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--profile", default="quick", help="profile name (quick, paper) or .json")
    p.add_argument("--model", choices=(*FAMILIES, "all"), default="all",
                   help="which family's grid (default: both)")
    p.add_argument("--list", action="store_true",
                   help="print every configuration of the grid with its weight count and exit")
    p.add_argument("--config", action="append", default=[], metavar="ID",
                   help="run only this configuration of the grid (repeatable; an id as printed "
                        "by --list); a partial search writes records only")
    p.add_argument("--hands", type=Path, default=Path("dataset/derived/hands"),
                   help="ingested hand crops (frames.npy, index.parquet)")
    p.add_argument("--work", type=Path, default=None,
                   help="run records folder (default dataset/derived/grid/<profile>)")
    p.add_argument("--tables", type=Path, default=Path("reports/tables"),
                   help="where the tables and classifier_summary.json go")
    p.add_argument("--models", type=Path, default=Path("dataset/derived/models"),
                   help="where the best model of each family is saved")
    p.add_argument("--scheduler", default=LOCAL,
                   help="'local' (a LocalCluster, default), 'inline' (this process, no Dask), "
                        "or the address of a running Dask scheduler (tcp://host:8786)")
    p.add_argument("--workers", type=int, default=None,
                   help="LocalCluster worker processes (default: one per core)")
    p.add_argument("--connect-timeout", type=float, default=5.0,
                   help="seconds to wait for --scheduler ADDRESS")
    p.add_argument("--discard-stale", action="store_true",
                   help="delete run records made from another dataset instead of stopping")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--paper-exact", action="store_true",
                   help="keep the grid's final models trained exactly as the paper's method "
                        "(skip the deployed models' budget and augmentation, classifier.deploy)")


def _list(prof, families: tuple[str, ...]) -> None:
    for f in families:
        configs = prof.grids[f].configs()
        print(f"# {f}: {len(configs)} configurations, n = {prof.grids[f].n}")
        print(f"{'id':<34} {'F':<18} {'S':>4} {'D':<11} {'P':<11} {'weights':>11}")
        for c in configs:
            col = paper_columns(c)
            print(f"{c.cid:<34} {col['F']:<18} {col['S']:>4} {col['D']:<11} {col['P']:<11} "
                  f"{weight_count(c):>11,}")


def run(args: argparse.Namespace) -> int:
    prof = load_classifier_profile(args.profile)
    families = FAMILIES if args.model == "all" else (args.model,)
    families = tuple(f for f in families if f in prof.grids)
    if not families:
        raise UserError(f"profile {prof.name!r} has no {args.model} grid")
    if args.list:
        try:
            _list(prof, families)
        except BrokenPipeError:  # `--list | head`: the reader has what it wanted
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115 (keeps the exit flush quiet)
        return 0
    configs = None
    if args.config:
        if len(families) != 1:
            raise UserError("--config needs --model cnn or --model lrcn")
        configs = {families[0]: select_configs(prof, families[0], args.config)}
    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers {args.workers}: expected at least 1")

    from pipeline.classify.data import load_hands
    from pipeline.classify.study import run_study

    data = load_hands(args.hands)
    work = args.work or Path("dataset/derived/grid") / Path(prof.name).stem
    with dask_client(args.scheduler, args.workers, args.connect_timeout) as client:
        summary = run_study(prof, families, data, work, args.tables, args.models, client,
                            configs=configs, discard_stale=args.discard_stale,
                            progress=not args.no_progress)
    if summary is None:
        print(f"partial search: records in {work}; tables not written")
        return 0
    for p, entry in summary["protocols"].items():
        parts = [f"{f} {entry[f]['accuracy']:.2f}%" for f in families if entry.get(f)]
        parts.append(f"baseline {entry['baseline']['accuracy']:.2f}%")
        print(f"{p}: " + ", ".join(parts))
    if set(families) == set(prof.grids):
        from pipeline.classify.deploy import deploy_cli_step, generalisation_cli_step
        if not args.paper_exact:
            deploy_cli_step(args.profile, data, args.models, args.tables, summary, prof.seed)
        generalisation_cli_step(args.profile, data, args.models, args.tables)
    print(f"tables in {args.tables}, models in {args.models}")
    return 0
