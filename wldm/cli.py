"""Command line: ``wldm <command>`` (also ``python -m wldm <command>``)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from wldm.interrupt import sigterm_unwinds


def _user_errors() -> tuple[type[BaseException], ...]:
    """What bad input raises: shown as one line from the command line (``WLDM_TRACEBACK=1``: in full)."""
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from wldm.rundir import OutputLockedError

    return (ValueError, FileNotFoundError, FileExistsError, PermissionError, ModuleNotFoundError, OutputLockedError,
            HydraException, OmegaConfBaseException)


def main(argv: list[str] | None = None) -> int:
    """``wldm ARGS`` (``argv``: the arguments; ``None``: the command line's, and bad input is then reported
    as ``wldm: error: ...`` with exit status 2 instead of raised)."""
    # `kill` unwinds: collectors stop their worker processes, partial outputs stay partial
    with sigterm_unwinds():
        if argv is not None or os.environ.get("WLDM_TRACEBACK"):
            return _main(argv)
        try:
            return _main(argv)
        except _user_errors() as e:
            print(f"wldm: error: {e}", file=sys.stderr)
            return 2


def _publish_or_report(args) -> int:
    """``wldm results publish`` and ``wldm report``."""
    from wldm.reproduce.frontpage import report

    results = Path(args.results)
    if args.command == "report":
        page = report(results, figures=not args.no_figures)
        print(f"{results / 'README.md'}: {len(page.splitlines())} lines")
        return 0
    from wldm.reproduce.publish import publish

    into = publish(Path(args.source), [Path(d) for d in args.evals], results, command=args.reproduce_command)
    print(f"{into}: published; run `wldm report` to regenerate the front page")
    return 0


def _main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["train"] and ("-m" in argv or "--multirun" in argv):  # a sweep: Hydra parses its command line
        return _multirun_train(argv[1:])
    if argv[:1] == ["floor"] and argv[1:2] not in (["-h"], ["--help"]):  # its own options, all passed on
        from wldm.floor import main as floor_main

        return floor_main(argv[1:])
    parser = argparse.ArgumentParser(prog="wldm", description="WL-DM on TorchRL")
    sub = parser.add_subparsers(dest="command", required=True)
    q = sub.add_parser("quickstart", help="the small embedded default job (make run)")
    q.add_argument("overrides", nargs="*", help="config overrides, e.g. seed=1 out_dir=outputs/qs")
    q.add_argument("--export", metavar="RUNS", default=None,
                   help="instead: export RUNS/{wldm,vbet}/last.pt (a quick reproduce runs folder) as the committed "
                        "policies of wldm/assets/quickstart")
    tr = sub.add_parser("train", help="train a method (Hydra overrides, e.g. experiment=mw method=vbet epochs=2); "
                                      "-m key=a,b sweeps through Hydra's launcher (hydra/launcher=...)")
    tr.add_argument("overrides", nargs="*")
    ev = sub.add_parser("eval", help="evaluate a checkpoint on held-out combinations (checkpoint=PATH ...)")
    ev.add_argument("overrides", nargs="*")
    rp = sub.add_parser("reproduce", help="collect, train and evaluate the methods of a paper table")
    rp.add_argument("table", help="a paper table of configs/reproduce.yaml (table1 ... table8), a study of configs/studies/, or one given as +tables.NAME=[...]")
    rp.add_argument("--suite", default="metaworld")
    rp.add_argument("--quick", action="store_true", help="fewer epochs and runs, same protocol shape")
    rp.add_argument("--threads", type=int, default=None, help="torch threads per job")
    rp.add_argument("--jobs", type=int, default=1, help="rows trained and evaluated at once, in worker processes")
    rp.add_argument("--seeds", type=int, default=None,
                    help="train and evaluate each row with seeds 0..N-1 (the table gives mean ± std over seeds)")
    rp.add_argument("--row", action="append", default=None, metavar="LABEL", dest="rows",
                    help="only this row of the table (repeat for more; they run and are reported in the order "
                         "given), its entry unchanged, so that its run is shared with the whole table's")
    rp.add_argument("--status", action="store_true",
                    help="print where the table's rows stand (steps, rates, time left, wall time so far); runs nothing")
    rp.add_argument("--estimate", action="store_true",
                    help="measure each row briefly and project the table's wall time (writes estimate.md); "
                         "trains nothing to keep")
    rp.add_argument("--launcher", choices=("slurm", "local"), default=None,
                    help="each (row, seed) a job of SLURM (or submitit's local processes), through submitit; "
                         "launcher.partition=... launcher.timeout_min=... set its resources")
    rp.add_argument("--no-wait", action="store_true",
                    help="with --launcher: submit and return; run the same command again to build the table")
    rp.add_argument("overrides", nargs="*", help="overrides of configs/reproduce.yaml")
    for p in (q, tr, ev, rp):
        p.add_argument("--config-dir", action="append", default=[], metavar="DIR",
                       help="a folder of your own configs (e.g. method/my_backbone.yaml), searched before wldm's; "
                            "with imports=[my_pkg.my_trunk] for the modules that register your trunks")
    col = sub.add_parser("collect", help="collect expert demonstrations into a dataset")
    col.add_argument("--suite", default=None)
    col.add_argument("--out", required=True, help="dataset directory to write")
    col.add_argument("--combos", nargs="*", default=None, help="combinations (default: all)")
    col.add_argument("--demos-per-combo", type=int, default=None)
    col.add_argument("--pixels", action="store_true", default=None, help="also store rendered frames")
    col.add_argument("--image-size", type=int, default=None)
    col.add_argument("--camera", default=None)
    col.add_argument("--workers", type=int, default=None)
    col.add_argument("--seed", type=int, default=None)
    col.add_argument("--overwrite", action="store_true", help="replace an existing dataset")
    col.add_argument("--no-progress", action="store_true")
    col.add_argument("overrides", nargs="*", help="config overrides of configs/collect.yaml (key=value)")
    data = sub.add_parser("data", help="inspect datasets")
    data_sub = data.add_subparsers(dest="data_command", required=True)
    info = data_sub.add_parser("info", help="combinations, demos, steps, split and hash of a dataset")
    info.add_argument("path")
    info.add_argument("--no-verify", action="store_true", help="skip the file hash check")
    info.add_argument("--split", default=None, help="one of the suite's other held-out sets (e.g. train15)")
    verify = data_sub.add_parser("verify", help="check every file of a dataset against its manifest, and its hash "
                                               "against one published beside results (--expect)")
    verify.add_argument("path")
    verify.add_argument("--expect", metavar="HASH", default=None,
                        help="the dataset hash the results were made on (a prefix of 8 or more hex digits)")
    res = sub.add_parser("results", help="table results JSONs")
    res_sub = res.add_subparsers(dest="results_command", required=True)
    merge = res_sub.add_parser("merge", help="merge the rows and seeds of tables' results.json into one JSON "
                                             "(e.g. results/runs/table1-mw-quick.json); never drops a row or seed")
    merge.add_argument("sources", nargs="+", help="results JSONs of one table (e.g. <out_dir>/table1-mw-quick/results.json)")
    merge.add_argument("--into", required=True, help="the JSON to merge them into (created if missing)")
    pub = res_sub.add_parser("publish", help="put a table into results/: its JSON at results/<suite>/<table>.json "
                                             "(merged: rows and seeds added) and its evaluations under results/runs/")
    pub.add_argument("source", help="a table's results JSON (e.g. <out_dir>/table1-mw-quick/results.json)")
    pub.add_argument("--evals", nargs="+", required=True, metavar="DIR",
                     help="folders holding its evaluations (e.g. <out_dir>/runs), searched recursively")
    pub.add_argument("--results", default="results", help="the results folder (default: results)")
    pub.add_argument("--command", default=None, dest="reproduce_command",
                     help="the command that makes the table, as the front page shows it")
    rep = sub.add_parser("report", help="regenerate results/README.md and its figures from the published tables")
    rep.add_argument("--results", default="results", help="the results folder (default: results)")
    rep.add_argument("--no-figures", action="store_true", help="write the page only")
    digest = data_sub.add_parser("digest", help="per-demonstration digests: where two collections of the same "
                                               "settings part (which demonstration, from which step)")
    digest.add_argument("path")
    digest.add_argument("--write", metavar="JSON", default=None, help="write the digests to this file")
    digest.add_argument("--compare", metavar="JSON", default=None,
                        help="compare with digests written before (e.g. on another machine); exit 1 if they differ")
    an = sub.add_parser("analyze", help="what an evaluation or checkpoint says beyond its score: turns (per-task turn "
                                        "counts of results.json files), kl (WL-DM's KL per dimension), probes (h_v probes)")
    an.add_argument("rest", nargs=argparse.REMAINDER, help="NAME and its arguments (`wldm analyze NAME --help`)")
    c = sub.add_parser("check", help="acceptance check of a suite's scene and expert")
    c.add_argument("rest", nargs=argparse.REMAINDER, help="arguments of python -m wldm.envs.check")
    fl = sub.add_parser("floor", help="the imitation floor of a dataset: state-only BC told the task order, run on "
                                      "the training combinations (--data DIR --out DIR ...)")
    fl.add_argument("rest", nargs=argparse.REMAINDER, help="arguments of python -m wldm.floor")
    # overrides may also follow the options (`wldm reproduce table1 --quick seed=1`)
    args, extra = parser.parse_known_args(argv)
    if extra:
        if not hasattr(args, "overrides") or any(e.startswith("-") for e in extra):
            parser.error(f"unrecognized arguments: {' '.join(extra)}")
        args.overrides = [*args.overrides, *extra]
    if getattr(args, "config_dir", None):
        from wldm.config import add_config_dir

        for folder in reversed(args.config_dir):  # the first given is searched first
            add_config_dir(folder)

    if args.command == "quickstart":
        from wldm.config import load_config
        from wldm.quickstart import export_pretrained, run

        if args.export:
            print(f"exported: {export_pretrained(args.export)}")
            return 0
        run(load_config("quickstart", args.overrides))
        return 0
    if args.command == "train":
        from wldm.config import load_config
        from wldm.train import train

        run_dir = train(load_config("train", args.overrides))
        print(f"checkpoint: {run_dir / 'last.pt'}")
        return 0
    if args.command == "eval":
        from wldm.config import load_config
        from wldm.eval.run import evaluate_checkpoint

        report = evaluate_checkpoint(load_config("eval", args.overrides))
        print(report.markdown())
        print(f"{len(report.episodes)} episodes in {report.seconds:.0f} s")
        return 0
    if args.command == "reproduce":
        from wldm.reproduce import main as reproduce_main

        launch = ([f"launcher.kind={args.launcher}"] if args.launcher else []) + (["launcher.wait=false"] if args.no_wait else [])
        if args.no_wait and not args.launcher and not any(o.startswith("launcher.kind=") for o in args.overrides):
            raise ValueError("--no-wait submits jobs to a scheduler: give --launcher slurm (or local) with it")
        reproduce_main(args.table, args.suite, args.quick, [*launch, *args.overrides], args.threads, args.jobs,
                       args.status, args.estimate, args.seeds, args.rows)
        return 0
    if args.command == "collect":
        return _collect(args)
    if args.command == "data":
        import json

        from wldm.data.dataset import load_dataset

        if args.data_command == "digest":
            from wldm.data.digest import demonstration_digests, differences

            digests = demonstration_digests(args.path)
            if args.write:
                from wldm.atomic import write_json_atomic

                write_json_atomic(args.write, digests)
            if args.compare:
                lines = differences(json.loads(Path(args.compare).read_text()), digests)
                print("\n".join(lines) if lines else f"{args.path}: all {len(digests)} demonstrations as in {args.compare}")
                return 1 if lines else 0
            print(f"{args.path}: {len(digests)} demonstrations" + (f" -> {args.write}" if args.write else ""))
            return 0
        if args.data_command == "verify":
            from wldm.data.storage import check_expected_hash

            data = load_dataset(args.path, verify=True)
            check_expected_hash(data.hash, args.expect, args.path)
            print(f"{args.path}: every file matches its manifest; hash {data.hash}"
                  + (" (as expected)" if args.expect else ""))
            return 0
        print(load_dataset(args.path, verify=not args.no_verify, split=args.split).summary())
        return 0
    if args.command == "report" or (args.command == "results" and args.results_command == "publish"):
        return _publish_or_report(args)
    if args.command == "results":
        import json

        from wldm.reproduce.merge import merge_into, merge_tables

        new = None  # the sources merged in memory first: a conflict leaves --into as it was
        for source in args.sources:
            summary = json.loads(Path(source).read_text())
            new = summary if new is None else merge_tables(new, summary, ", ".join(args.sources[:1]), source)
        merged = merge_into(new, args.into, new_name=", ".join(args.sources))
        print(f"{args.into}: " + "; ".join(f"{label} seeds {row['seeds']}" for label, row in merged["rows"].items()))
        return 0
    if args.command == "analyze":
        from wldm.analyze import main as analyze_main

        return analyze_main(args.rest)
    if args.command == "check":
        from wldm.envs.check import main as check_main

        return check_main(args.rest)
    if args.command == "floor":
        from wldm.floor import main as floor_main

        return floor_main([*args.rest, "--help"])
    parser.error(f"unknown command {args.command!r}")
    return 2


def _multirun_train(args: list[str]) -> int:
    """``wldm train -m [--config-dir DIR] key=a,b ...``: :func:`wldm.sweep.multirun_train`."""
    from wldm.config import add_config_dir
    from wldm.sweep import multirun_train

    overrides, folders, rest = [], [], iter(args)
    for arg in rest:
        if arg in ("-m", "--multirun"):
            continue
        if arg == "--config-dir":
            folders.append(next(rest, None) or "")
        elif arg.startswith("--config-dir="):
            folders.append(arg.split("=", 1)[1])
        elif arg.startswith("-"):
            raise ValueError(f"wldm train -m: unknown option {arg!r}; expected overrides key=a,b and --config-dir DIR")
        else:
            overrides.append(arg)
    for folder in reversed(folders):
        add_config_dir(folder)
    return multirun_train(overrides)


def _collect(args: argparse.Namespace) -> int:
    import time

    from omegaconf import OmegaConf

    from wldm.config import load_config
    from wldm.data.collect import CollectConfig, collect
    from wldm.data.storage import read_meta

    # the expert's settings are the suite's (no fixed schema): `expert.dart_std=0.02` adds the key
    overrides = [f"+{o}" if o.startswith("expert.") else o for o in args.overrides]
    cfg = OmegaConf.to_container(load_config("collect", overrides), resolve=True)
    flags = {
        "suite": args.suite,
        "combos": args.combos,
        "demos_per_combo": args.demos_per_combo,
        "pixels": args.pixels,
        "image_size": args.image_size,
        "camera": args.camera,
        "workers": args.workers,
        "seed": args.seed,
    }
    cfg.update({k: v for k, v in flags.items() if v is not None})
    config = CollectConfig(**cfg)
    t0 = time.perf_counter()
    out = collect(config, args.out, overwrite=args.overwrite, progress=not args.no_progress)
    meta = read_meta(out)
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    print(
        f"wrote {out}: {meta['n_episodes']} demos, {meta['n_steps']} steps, "
        f"kept {meta['collection']['kept']}, rejected {meta['collection']['rejected']}, "
        f"{size / 2**20:.1f} MiB, {time.perf_counter() - t0:.0f} s"
    )
    return 0
