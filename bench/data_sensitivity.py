"""Does this machine's Meta-World data depend on what can differ between two x86 machines? (a diagnostic)

    .venv/bin/python bench/data_sensitivity.py [--data data/mw] [--combos DOWB ODWB BWDO] [--demos 2]

1. *Demonstrations*: collects ``--demos`` demonstrations of each of ``--combos`` once as this machine
   does, then under numpy's SIMD dispatch turned off (``NPY_DISABLE_CPU_FEATURES``), under older
   OpenBLAS kernels (``OPENBLAS_CORETYPE``) and with one OpenMP thread, each in a fresh process, and
   compares the demonstrations' digests (:mod:`wldm.data.digest`) with the first collection's.
2. *k-means* (with ``--data``, a full dataset): refits its action bins with 1 to 64 OpenMP threads and
   under the same kernels, and gives the dataset hash each would have.

Prints one line per setting. A setting that changes the data names a library whose dispatch the data
depends on; two machines whose collections differ (``wldm data digest --compare``) can be checked
against these lines.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

SETTINGS = {
    "as this machine runs": {},
    "numpy SIMD dispatch off": {"NPY_DISABLE_CPU_FEATURES": "AVX2,FMA3,F16C,AVX"},
    "OpenBLAS Sandybridge kernels": {"OPENBLAS_CORETYPE": "Sandybridge"},
    "OpenBLAS Prescott kernels": {"OPENBLAS_CORETYPE": "Prescott"},
    "one OpenMP thread": {"OMP_NUM_THREADS": "1"},
}

REFIT = """
import json, sys
from pathlib import Path
from tensordict import TensorDict
from threadpoolctl import threadpool_limits
from wldm.data.kmeans import ActionKMeans
from wldm.data.storage import content_hash, file_manifest
root, threads = Path(sys.argv[1]), [int(t) for t in sys.argv[2:]]
steps = TensorDict.load_memmap(root / "steps", mode="r+", allow_pickle=False)
episodes = TensorDict.load_memmap(root / "episodes", allow_pickle=False)
centers = TensorDict.load_memmap(root / "kmeans", mode="r+", allow_pickle=False)
train = steps["action"][~episodes["is_test"][steps["episode"]]]
for n in threads:
    with threadpool_limits(n, user_api="openmp"):
        km = ActionKMeans.fit(train, n_clusters=centers["centers"].shape[0], seed=0)
    centers["centers"].copy_(km.centers)
    for s in range(0, steps.shape[0], 65536):
        steps["skill", "cluster"][s : s + 65536] = km.assign(steps["action"][s : s + 65536])
    print(json.dumps({"threads": n, "hash": content_hash(file_manifest(root))}), flush=True)
"""


def collect(out: Path, combos: list[str], demos: int, env: dict) -> dict:
    command = [sys.executable, "-m", "wldm", "collect", "--suite", "metaworld", "--out", str(out), "--combos", *combos,
               "--demos-per-combo", str(demos), "--workers", "1", "--no-progress"]
    subprocess.run(command, env=os.environ | env, check=True, capture_output=True)
    from wldm.data.digest import demonstration_digests

    return {k: v["sha256"] for k, v in demonstration_digests(out).items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--combos", nargs="+", default=["DOWB", "ODWB", "BWDO"])
    parser.add_argument("--demos", type=int, default=2)
    parser.add_argument("--data", default=None, help="a full dataset whose k-means to refit (copied first)")
    args = parser.parse_args()
    from wldm.machine import machine

    print(f"machine: {machine()}")
    with tempfile.TemporaryDirectory() as tmp:
        reference = None
        for name, env in SETTINGS.items():
            digests = collect(Path(tmp) / name.replace(" ", "_"), args.combos, args.demos, env)
            reference = reference or digests
            same = sum(digests.get(k) == v for k, v in reference.items())
            print(f"demonstrations, {name}: {same} of {len(reference)} as collected first")
        if args.data:
            copy = Path(tmp) / "data"
            shutil.copytree(args.data, copy)
            original = json.loads((Path(args.data) / "meta.json").read_text())["hash"]
            for name, env in SETTINGS.items():
                if "OMP_NUM_THREADS" in env:
                    continue
                done = subprocess.run([sys.executable, "-c", REFIT, str(copy), *map(str, (1, 2, 4, 8, 16, 32, 64))],
                                      env=os.environ | env, check=True, capture_output=True, text=True)
                for line in done.stdout.splitlines():
                    refit = json.loads(line)
                    verdict = "the dataset's hash" if refit["hash"] == original else f"another hash, {refit['hash'][:12]}"
                    print(f"k-means refitted, {name}, {refit['threads']} OpenMP threads: {verdict}")


if __name__ == "__main__":
    main()
