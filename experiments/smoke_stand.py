"""The main job from Python: the standing smoke sweep and its report, timed.

    python3 -m experiments.smoke_stand [--out runs/smoke_stand] [--resume]

Same as `hzd sweep configs/smoke_stand.yaml --out RUN_DIR && hzd report RUN_DIR`.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


CONFIG = Path(__file__).resolve().parents[1] / "configs" / "smoke_stand.yaml"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", default="runs/smoke_stand")
    p.add_argument("--resume", action="store_true")
    a = p.parse_args()
    from hzd_jax.lab.config import load_config
    from hzd_jax.lab.report import make_report
    from hzd_jax.lab.sweep import run_sweep

    t0 = time.perf_counter()
    s = run_sweep(load_config(CONFIG), a.out, resume=a.resume, config_path=str(CONFIG))
    t1 = time.perf_counter()
    r = make_report(a.out)
    t2 = time.perf_counter()
    print(json.dumps({"rollouts": s["rollouts"], "survival_rate": s["survival_rate"], "causes": s["causes"],
                      "sweep_seconds": t1 - t0, "compile_seconds": s["compile_seconds"],
                      "report_seconds": t2 - t1, "total_seconds": t2 - t0, "report": r["report"],
                      "videos": r["videos"], "render_error": r["render_error"]}, default=float))


if __name__ == "__main__":
    main()
