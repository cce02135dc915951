"""Command line: ``wldm <command>`` (also ``python -m wldm <command>``)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from wldm.cli_parser import build_parser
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
    parser = build_parser()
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
    return COMMANDS[args.command](args)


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

    from wldm.config import import_modules, load_config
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
    import_modules(cfg.pop("imports"))  # a suite of the user's registers itself on import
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


def _quickstart(args: argparse.Namespace) -> int:
    """``wldm quickstart``: the small embedded default job (``--export``: the committed policies)."""
    from wldm.config import load_config
    from wldm.quickstart import export_pretrained, run

    if args.export:
        print(f"exported: {export_pretrained(args.export)}")
        return 0
    run(load_config("quickstart", args.overrides))
    return 0


def _train(args: argparse.Namespace) -> int:
    """``wldm train OVERRIDES``: one training run."""
    from wldm.config import load_config
    from wldm.train import train

    run_dir = train(load_config("train", args.overrides))
    print(f"checkpoint: {run_dir / 'last.pt'}")
    return 0


def _eval(args: argparse.Namespace) -> int:
    """``wldm eval checkpoint=PATH ...``: the held-out protocol."""
    from wldm.config import load_config
    from wldm.eval.run import evaluate_checkpoint

    report = evaluate_checkpoint(load_config("eval", args.overrides))
    print(report.markdown())
    print(f"{len(report.episodes)} episodes in {report.seconds:.0f} s")
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    """``wldm reproduce TABLE ...``: a paper table or a study."""
    from wldm.envs.registry import DEFAULT_SUITE
    from wldm.reproduce import main as reproduce_main

    launch = ([f"launcher.kind={args.launcher}"] if args.launcher else []) + (["launcher.wait=false"] if args.no_wait else [])
    if args.no_wait and not args.launcher and not any(o.startswith("launcher.kind=") for o in args.overrides):
        raise ValueError("--no-wait submits jobs to a scheduler: give --launcher slurm (or local) with it")
    reproduce_main(args.table, args.suite or DEFAULT_SUITE, args.quick, [*launch, *args.overrides], args.threads, args.jobs,
                   args.status, args.estimate, args.seeds, args.rows)
    return 0


def _data(args: argparse.Namespace) -> int:
    """``wldm data info | verify | digest``."""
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


def _results(args: argparse.Namespace) -> int:
    """``wldm results merge``, ``compare`` and ``difference`` (``publish``: :func:`_publish_or_report`)."""
    if args.results_command == "publish":
        return _publish_or_report(args)
    if args.results_command == "compare":
        return _compare(args)
    if args.results_command == "difference":
        return _difference(args)
    import json

    from wldm.reproduce.merge import merge_into, merge_tables

    new = None  # the sources merged in memory first: a conflict leaves --into as it was
    for source in args.sources:
        summary = json.loads(Path(source).read_text())
        new = summary if new is None else merge_tables(new, summary, ", ".join(args.sources[:1]), source)
    merged = merge_into(new, args.into, new_name=", ".join(args.sources))
    print(f"{args.into}: " + "; ".join(f"{label} seeds {row['seeds']}" for label, row in merged["rows"].items()))
    return 0


def _compare(args: argparse.Namespace) -> int:
    """``wldm results compare RERUN --against COMMITTED``: 0 when every shared (row, seed) is identical."""
    import json

    from wldm.reproduce.compare import compare_tables

    seeds = compare_tables(json.loads(Path(args.rerun).read_text()), json.loads(Path(args.against).read_text()),
                           args.rerun, args.against)
    for seed in seeds:
        print(seed.line())
    same = sum(s.identical for s in seeds)
    print(f"{same} of {len(seeds)} (row, seed) reproduced exactly")
    if any(s.other_cpu_kind for s in seeds if not s.identical):
        print("Training rounds differently on another CPU kind: compare with rows made on this one "
              "(docs/reproduce.md, 'To reproduce a committed row exactly').")
    return 0 if same == len(seeds) else 1


def _difference(args: argparse.Namespace) -> int:
    """``wldm results difference TABLE --against REFERENCE``: each row's paired difference, with its interval."""
    import json

    from wldm.reproduce.compare import paired_differences, table_bins, training_differences

    table = json.loads(Path(args.table).read_text())
    references = [json.loads(Path(path).read_text()) for path in args.against]
    rows = paired_differences(table, references, args.bins, args.table, args.against, args.same_cpu_kind)
    mine, theirs = training_differences(table, references[0])
    trained = f"{' '.join(mine) or 'nothing more'} against {' '.join(theirs) or 'nothing more'}"
    bins = args.bins or table_bins(table)
    print(f"{args.table} - {args.against[0]}, ordered success under {bins} bins (trained with {trained}):")
    for row in rows:
        print(row.line())
    return 0


def _analyze(args: argparse.Namespace) -> int:
    """``wldm analyze NAME ...``."""
    from wldm.analyze import main as analyze_main

    return analyze_main(args.rest)


def _check(args: argparse.Namespace) -> int:
    """``wldm check SUITE ...``: the expert's acceptance check."""
    from wldm.envs.check import main as check_main

    return check_main(args.rest)


def _floor(args: argparse.Namespace) -> int:
    """``wldm floor --help`` (its options are its own)."""
    from wldm.floor import main as floor_main

    return floor_main([*args.rest, "--help"])


COMMANDS = {"quickstart": _quickstart, "train": _train, "eval": _eval, "reproduce": _reproduce, "collect": _collect,
            "data": _data, "results": _results, "report": _publish_or_report, "analyze": _analyze, "check": _check,
            "floor": _floor}
