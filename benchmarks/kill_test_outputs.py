"""Kill test of output sets: ``cvtinfer analyze`` SIGKILLed mid-batch never leaves a mixed set.

An output folder is first filled by a complete run (``--cell-diameter 20``); then, ``--kills``
times, a run with other options (``--cell-diameter 24``, so that every file differs) is killed
at a random moment. Half of the runs pause 150 ms between the renames of each commit, so that
kills land inside commits too. After each kill the folder is checked twice: before recovery
(every set that does not verify must have its commit journal beside it) and after
``cvtinfer.io.outputset.recover`` (what the next run does first): every set must verify, i.e.
hold only files of one run. Writes ``benchmarks/results/robustness/kill_test.json``.

    python benchmarks/kill_test_outputs.py [--kills 20]
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUN = """
import sys, time
import cvtinfer.io.outputset as o
if sys.argv[1] == "pause":
    o._between_renames = lambda: time.sleep(0.15)
sys.argv = ["cvtinfer"] + sys.argv[2:]
from cvtinfer.cli import main
main()
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kills", type=int, default=20)
    args = ap.parse_args()
    import tifffile

    from cvtinfer.front.render import render_network, voronoi_network
    from cvtinfer.io.outputset import STAGING_SUFFIX, recover, verify_set

    rng = random.Random(0)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    stats = {"kills": 0, "in_commit": 0, "unverified_without_journal": 0, "mixed_after_recovery": 0,
             "sets_checked": 0}
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        imgs = d / "imgs"
        imgs.mkdir()
        for k in range(6):
            r = render_network(voronoi_network(120, seed=k, lloyd=8), cell_diameter_px=22, snr=10, seed=k)
            tifffile.imwrite(imgs / f"im{k}.tif", (r.image * 1000).astype("float32"))
        out = d / "out"
        base = ["analyze", str(imgs), "--no-infer", "--out", str(out)]
        subprocess.run([sys.executable, "-c", RUN, "plain", *base, "--cell-diameter", "20"], env=env, check=True,
                       capture_output=True)
        for trial in range(args.kills):
            mode = "pause" if trial % 2 else "plain"
            p = subprocess.Popen([sys.executable, "-c", RUN, mode, *base, "--cell-diameter", str(24 + trial % 3)],
                                 env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            time.sleep(rng.uniform(2.0, 9.0))
            p.send_signal(signal.SIGKILL)
            p.wait()
            stats["kills"] += 1
            journals = [j for j in out.glob(f".*{STAGING_SUFFIX}") if (j / "COMMIT").exists()]
            stats["in_commit"] += bool(journals)
            pending = {j.name.split(".")[1] for j in journals}
            for js in sorted(out.glob("*.json")):
                ok, _ = verify_set(js)
                if not ok and js.stem not in pending:
                    stats["unverified_without_journal"] += 1
            recover(out)
            for js in sorted(out.glob("*.json")):
                stats["sets_checked"] += 1
                ok, why = verify_set(js)
                if not ok:
                    stats["mixed_after_recovery"] += 1
                    print(f"MIXED after recovery: {js.name}: {why}")
    print(json.dumps(stats, indent=1))
    res = ROOT / "benchmarks" / "results" / "robustness" / "kill_test.json"
    res.parent.mkdir(parents=True, exist_ok=True)
    res.write_text(json.dumps(stats, indent=1) + "\n")
    print(f"wrote {res}")


if __name__ == "__main__":
    main()
