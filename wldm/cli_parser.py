"""The ``wldm`` command line's parser: one function per group of commands."""

from __future__ import annotations

import argparse


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``wldm <command> ...``."""
    parser = argparse.ArgumentParser(prog="wldm", description="WL-DM on TorchRL")
    sub = parser.add_subparsers(dest="command", required=True)
    _run_commands(sub)
    _data_commands(sub)
    _results_commands(sub)
    _tool_commands(sub)
    return parser


def _run_commands(sub) -> None:
    """quickstart, train, eval, reproduce."""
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
    rp.add_argument("--suite", default=None, help="a registered suite (default: metaworld; a suite of your own "
                                                  "with imports=[my_pkg.my_suite])")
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


def _data_commands(sub) -> None:
    """collect, data info | verify | digest."""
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
    digest = data_sub.add_parser("digest", help="per-demonstration digests: where two collections of the same "
                                               "settings part (which demonstration, from which step)")
    digest.add_argument("path")
    digest.add_argument("--write", metavar="JSON", default=None, help="write the digests to this file")
    digest.add_argument("--compare", metavar="JSON", default=None,
                        help="compare with digests written before (e.g. on another machine); exit 1 if they differ")


def _results_commands(sub) -> None:
    """results merge | compare | difference | publish, report."""
    res = sub.add_parser("results", help="table results JSONs")
    res_sub = res.add_subparsers(dest="results_command", required=True)
    merge = res_sub.add_parser("merge", help="merge the rows and seeds of tables' results.json into one JSON "
                                             "(e.g. results/runs/table1-mw-quick.json); never drops a row or seed")
    merge.add_argument("sources", nargs="+", help="results JSONs of one table (e.g. <out_dir>/table1-mw-quick/results.json)")
    merge.add_argument("--into", required=True, help="the JSON to merge them into (created if missing)")
    cmp = res_sub.add_parser("compare", help="does a rerun reproduce a committed table? every (row, seed) both hold, "
                                             "value for value and its data's hash; exit 1 where one differs")
    cmp.add_argument("rerun", help="the rerun's results JSON (e.g. <out_dir>/table1-mw-quick/results.json)")
    cmp.add_argument("--against", required=True, help="the committed table (e.g. results/metaworld/table1.json)")
    dif = res_sub.add_parser("difference", help="how far a table trained differently (e.g. precision=bf16) is from "
                                                "another of the same evaluation: each row's paired difference over the "
                                                "seeds both hold, with its t interval")
    dif.add_argument("table", help="a table's results JSON (e.g. results/runs/mw_table1_bf16/table1-mw-quick-bf16.json)")
    dif.add_argument("--against", required=True, nargs="+",
                     help="the reference table (e.g. results/metaworld/table1.json), or several: each (row, seed) from "
                          "the first that holds it made on the table's CPU kind, else the first that holds it")
    dif.add_argument("--same-cpu-kind", action="store_true",
                     help="leave out the seeds whose reference was made on another CPU kind")
    dif.add_argument("--bins", default=None, help="the bins mode (default: the table's first)")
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


def _tool_commands(sub) -> None:
    """analyze, check, floor."""
    an = sub.add_parser("analyze", help="what an evaluation or checkpoint says beyond its score: turns (per-task turn "
                                        "counts of results.json files), kl (WL-DM's KL per dimension), probes (h_v probes)")
    an.add_argument("rest", nargs=argparse.REMAINDER, help="NAME and its arguments (`wldm analyze NAME --help`)")
    c = sub.add_parser("check", help="acceptance check of a suite's scene and expert")
    c.add_argument("rest", nargs=argparse.REMAINDER, help="arguments of python -m wldm.envs.check")
    fl = sub.add_parser("floor", help="the imitation floor of a dataset: state-only BC told the task order, run on "
                                      "the training combinations (--data DIR --out DIR ...)")
    fl.add_argument("rest", nargs=argparse.REMAINDER, help="arguments of python -m wldm.floor")
