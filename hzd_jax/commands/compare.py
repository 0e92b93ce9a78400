"""`hzd compare`: sweeps run on the same samples, each against the first.

    hzd compare RUN_DIR RUN_DIR [RUN_DIR ...] [--names A,B,...] [--bins 4] [--common] [--out DIR] [--json]

The same from Python: hzd_jax.lab.compare.compare_runs.
"""

from __future__ import annotations


def _cmd_compare(args) -> int:
    from ._output import emit
    from ..lab.compare import compare_runs, summary_text

    names = args.names.split(",") if args.names else None
    res = compare_runs(args.runs, names, args.out, bins=args.bins, common_rollouts=args.common)
    emit(res, args.json, summary_text(res))
    return 0


def register(sub) -> None:
    a = sub.add_parser("compare", help="paired comparison of sweeps with the same samples (survival, axes, envelopes)")
    a.add_argument("runs", nargs="+", metavar="RUN_DIR", help="`hzd sweep` run directories; the first is the baseline")
    a.add_argument("--names", help="labels of the runs, comma-separated (default: the directory names)")
    a.add_argument("--bins", type=int, default=4, help="quantile bins for axes with more than 8 distinct values")
    a.add_argument("--common", action="store_true",
                   help="compare the rollouts both runs have (an interrupted sweep: its finished chunks)")
    a.add_argument("--out", metavar="DIR", help="write DIR/compare.json (and DIR/envelopes.png for `factors` sweeps)")
    a.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    a.set_defaults(func=_cmd_compare)
