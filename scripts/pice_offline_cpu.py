"""CPU time (and wall time) of PICE's offline training with each evaluation on dataset files.

On a loaded shared machine the wall time of ``kneetune bench pice-offline`` is inflated by the
other processes; the process's CPU time is what the training costs on an idle core.  Best of 3
(regularised) or 1 (paper) trainings after a warm-up; single-threaded BLAS recommended
(``OPENBLAS_NUM_THREADS=1``).  Used in docs/pice.md ("The regularised evaluation: measured").

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src python scripts/pice_offline_cpu.py A.parquet [B.parquet ...]
"""

from __future__ import annotations

import sys
import time

from kneetune.tuners import pice
from kneetune.tuners.pice import PICEConfig
from kneetune.task.dataset import read_datasets


def main(files: list[str]) -> None:
    datas = [read_datasets([f]) for f in files]
    for evaluation in ("regularised", "paper"):
        cfg = PICEConfig(evaluation=evaluation)
        pice.train_offline(datas[0], cfg, 0)  # warm-up: numba compiles or loads its cache
        for f, d in zip(files, datas, strict=True):
            cpu, wall = float("inf"), float("inf")
            for _ in range(3 if evaluation == "regularised" else 1):
                c0, w0 = time.process_time(), time.perf_counter()
                res = pice.train_offline(d, cfg, 0)
                cpu, wall = min(cpu, time.process_time() - c0), min(wall, time.perf_counter() - w0)
            print(f"{evaluation:11s} {f}: cpu {cpu:.3f} s, wall {wall:.3f} s, "
                  f"{sum(r.converged for r in res)}/4 phases converged", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
