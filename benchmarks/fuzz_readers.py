"""A long fuzz campaign of every reader: tracebacks, memory and mixed outputs, counted.

The mutants and judges of ``tests/fuzzing.py`` (the default tests run a small subset of them),
in larger numbers, plus a few real zip bombs (network archives holding 1 GiB of deflated zeros
in a known or an unknown member) and huge declared image sizes. For every mutant the outcome
is ``read``, ``refused`` (the reader's own one-line error), ``traceback`` (anything else) or,
for journals, ``mixed`` (a resumed library that is not the uninterrupted one). Memory: the
process's peak RSS is reset before every mutant (Linux ``/proc/self/clear_refs``) and read after
it (``VmHWM``), so each mutant's own peak is known; the campaign states its bound
(``--rss-bound``, default 512 MiB, imports included) and counts the mutants whose peak exceeded
it.

Only the public API is used (``tests/fuzzing.api``), so the same campaign runs on an older
cvtinfer: ``PYTHONPATH=/path/to/0.1.0 python benchmarks/fuzz_readers.py --tag v0.1.0``.

Writes ``benchmarks/results/fuzz/<tag>.json`` (counts per reader and outcome, the first
examples of each failure, RSS) and ``benchmarks/results/fuzz/<tag>.md``.

Run: ``python benchmarks/fuzz_readers.py [--cases 60] [--tag current]`` (about 3 min on 2 cores).
"""

from __future__ import annotations

import argparse
import collections
import json
import re
import resource
import sys
import tempfile
import time
import traceback
import warnings
import zipfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

import fuzzing as fz  # noqa: E402 - after the path insert

OUT = HERE / "results" / "fuzz"


def _rss_mib() -> float:
    """Peak RSS of this process since the last :func:`_reset_peak` (VmHWM; ru_maxrss where unavailable)."""
    try:
        with open("/proc/self/status") as fh:
            return int(re.search(r"VmHWM:\s+(\d+)", fh.read()).group(1)) / 1024.0
    except (OSError, AttributeError):
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _reset_peak() -> bool:
    """Reset the peak RSS to the current RSS (Linux: ``5`` into ``/proc/self/clear_refs``)."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


class Campaign:
    """Counts outcomes per reader; keeps the first examples of every failure."""

    def __init__(self, rss_bound_mib: float):
        self.counts: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
        self.examples: dict[str, list[str]] = collections.defaultdict(list)
        self.escapes: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
        self.rss_bound = rss_bound_mib
        self.over_bound = 0
        self.largest_rise = (0.0, "")
        self.largest_peak = (0.0, "")
        self.slowest = (0.0, "")
        self.per_mutant = _reset_peak()  # True: each mutant's own peak is measured

    def judge(self, reader: str, label: str, check, *args) -> None:
        if self.per_mutant:
            _reset_peak()
        before, t = _rss_mib(), time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                outcome = check(*args)
        except AssertionError as exc:
            outcome = "bad message"
            self._example(reader, outcome, label, str(exc)[:200])
        except Exception as exc:  # noqa: BLE001 - counting what escapes is the point
            outcome = "traceback"
            self.escapes[reader][type(exc).__name__] += 1
            where = traceback.extract_tb(exc.__traceback__)[-1]
            self._example(reader, outcome, label, f"{type(exc).__name__}: {str(exc)[:120]} "
                                                  f"({Path(where.filename).name}:{where.lineno})")
        if outcome == "mixed":
            self._example(reader, outcome, label, "resumed library differs from the uninterrupted one")
        self.counts[reader][outcome] += 1
        after, spent = _rss_mib(), time.perf_counter() - t
        if after > self.rss_bound:
            self.over_bound += 1
            self._example(reader, "over the RSS bound", label, f"peak {after:.0f} MiB")
        if after > self.largest_peak[0]:
            self.largest_peak = (after, f"{reader}: {label}")
        if after - before > self.largest_rise[0]:
            self.largest_rise = (after - before, f"{reader}: {label}")
        if spent > self.slowest[0]:
            self.slowest = (spent, f"{reader}: {label}")

    def _example(self, reader, outcome, label, text):
        if len(self.examples[f"{reader}/{outcome}"]) < 8:
            self.examples[f"{reader}/{outcome}"].append(f"{label}: {text}")


def run(n: int, seed: int, rss_bound: float) -> tuple[Campaign, dict]:
    a = fz.api()
    c = Campaign(rss_bound)
    rng = np.random.default_rng(seed)
    tmp = Path(tempfile.mkdtemp(prefix="cvtinfer-fuzz-"))

    # images: 12 seed files x 4 byte mutations x n, and huge declared sizes
    images = fz.seed_images(tmp)
    for name, src in images.items():
        data = src.read_bytes()
        for mname, mutate in fz.MUTATIONS.items():
            for k in range(n):
                p = tmp / f"m_{name}"
                p.write_bytes(mutate(data, rng))
                c.judge("images", f"{mname} #{k} of {name}", fz.check_image, a, p)
    for w, h in ((100_000, 100_000), (65_535, 65_535), (30_000, 30_000), (2**31 - 1, 2)):
        p = tmp / "huge.tif"
        fz.tiff_with_size(p, w, h)
        c.judge("images", f"TIFF declaring {w} x {h}", fz.check_image, a, p)

    # networks: bytes, structure, and real bombs
    net = fz.seed_network(tmp)
    data, base = net.read_bytes(), fz.zip_members(net)
    for mname, mutate in fz.MUTATIONS.items():
        for k in range(2 * n):
            p = tmp / "m_net.npz"
            p.write_bytes(mutate(data, rng))
            c.judge("networks", f"{mname} #{k}", fz.check_network, a, p)
    for k in range(8 * n):
        p = tmp / "s_net.npz"
        p.write_bytes(fz.network_structural(base, rng))
        c.judge("networks", f"structural #{k}", fz.check_network, a, p)
    for member, shape in (("padding.npy", (1 << 27,)), ("vertices.npy", (1 << 26, 2)), ("cell_vertices.npy", (1 << 27,))):
        p = tmp / "bomb.npz"
        _bomb(p, base, member, shape)
        c.judge("networks", f"zip bomb: 1 GiB of zeros in {member} ({p.stat().st_size >> 20} MiB on disk)",
                fz.check_network, a, p)

    # libraries: table and card bytes, card JSON structure
    lib = _small_library(tmp)
    csv, card = lib.read_bytes(), lib.with_suffix(".json").read_bytes()
    card_obj = json.loads(card)
    for target in ("card", "table", "table without card"):
        for mname, mutate in fz.MUTATIONS.items():
            for k in range(n // 2):
                p = tmp / "libm" / "lib.csv"
                p.parent.mkdir(exist_ok=True)
                p.with_suffix(".json").unlink(missing_ok=True)
                p.write_bytes(csv if target == "card" else mutate(csv, rng))
                if target != "table without card":
                    p.with_suffix(".json").write_bytes(mutate(card, rng) if target == "card" else card)
                c.judge("libraries", f"{mname} #{k} of the {target}", fz.check_library, a, p, target == "card")
    for k in range(8 * n):
        p = tmp / "libs" / "lib.csv"
        p.parent.mkdir(exist_ok=True)
        p.write_bytes(csv)
        p.with_suffix(".json").write_text(fz.card_structural(card_obj, rng))
        c.judge("libraries", f"card JSON mutant #{k}", fz.check_library, a, p)

    # scenes: bytes and lines
    import sim

    text = sim.scenes.cyclic(p0=4.2, e=0.3, seed=1).to_toml()
    for mname, mutate in fz.MUTATIONS.items():
        for k in range(2 * n):
            p = tmp / "m.toml"
            p.write_bytes(mutate(text.encode(), rng))
            c.judge("scenes", f"{mname} #{k}", fz.check_scene, a, p)
    for k in range(8 * n):
        p = tmp / "s.toml"
        p.write_text(fz.scene_structural(text, rng))
        c.judge("scenes", f"line mutant #{k}", fz.check_scene, a, p)

    # journals: an interrupted static build's journal, mutated, resumed
    ref = tmp / "jref" / "lib.csv"
    fz.build(a, "static", ref)
    reference = ref.read_bytes()
    own = fz.interrupted_journal(a, "static", tmp / "jown" / "lib.csv", after=4)
    foreign = fz.interrupted_journal(a, "quench", tmp / "jforeign" / "lib.csv", after=5)
    for k in range(10 * n):
        out = tmp / "j" / f"{k}" / "lib.csv"
        out.parent.mkdir(parents=True)
        a.journal_path(out).write_bytes(fz.journal_structural(own, foreign, rng))
        c.judge("journals", f"journal mutant #{k}", fz.check_journal, a, out, reference)
    meta = {"mutants": sum(sum(v.values()) for v in c.counts.values()), "seed": seed, "cases": n}
    return c, meta


def _bomb(path: Path, base: dict[str, bytes], member: str, shape) -> None:
    header = fz._header("<f8" if member != "cell_vertices.npy" else "<i8", shape)
    n_bytes = int(np.prod(shape)) * 8
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        for k, v in base.items():
            if k != member:
                z.writestr(k, v)
        with z.open(member, "w", force_zip64=True) as fh:
            fh.write(header)
            chunk = bytes(1 << 24)
            while n_bytes > 0:
                fh.write(chunk[:min(n_bytes, len(chunk))])
                n_bytes -= len(chunk)


def _small_library(folder: Path) -> Path:
    import hashlib

    import pandas as pd

    src = HERE.parent / "models" / "static.csv"
    p = folder / "lib" / "lib.csv"
    p.parent.mkdir()
    t = pd.read_csv(src)
    t[t["view"] != "exact"].head(300).to_csv(p, index=False)
    card = json.loads(src.with_suffix(".json").read_text())
    card["inference"]["method"] = "knn"
    card["csv_sha256"] = hashlib.sha256(p.read_bytes()).hexdigest()
    p.with_suffix(".json").write_text(json.dumps(card))
    return p


def report(c: Campaign, meta: dict, tag: str, wall: float) -> dict:
    import cvtinfer

    readers = {r: dict(v) for r, v in c.counts.items()}
    failures = {r: sum(v.get(o, 0) for o in ("traceback", "mixed", "bad message")) for r, v in c.counts.items()}
    return {"tag": tag, "cvtinfer_version": cvtinfer.__version__, **meta, "wall_s": round(wall, 1),
            "outcomes": readers, "failures": failures, "escapes": {r: dict(v) for r, v in c.escapes.items()},
            "examples": dict(c.examples),
            "rss": {"bound_mib": c.rss_bound, "per_mutant": c.per_mutant, "peak_mib": round(c.largest_peak[0], 1),
                    "peak_at": c.largest_peak[1], "mutants_over_bound": c.over_bound,
                    "largest_rise_mib": round(c.largest_rise[0], 1), "largest_rise_at": c.largest_rise[1]},
            "slowest_s": round(c.slowest[0], 2), "slowest_at": c.slowest[1]}


def markdown(r: dict) -> str:
    lines = [f"# Fuzz campaign of the readers: {r['tag']} (cvtinfer {r['cvtinfer_version']})", "",
             f"`python benchmarks/fuzz_readers.py --cases {r['cases']} --tag {r['tag']}`: {r['mutants']} mutants, "
             f"seed {r['seed']}, {r['wall_s']} s.", "",
             "| reader | mutants | read | refused | traceback | mixed | bad message |", "|---|---|---|---|---|---|---|"]
    for name, v in r["outcomes"].items():
        lines.append(f"| {name} | {sum(v.values())} | {v.get('read', 0)} | {v.get('refused', 0)} | "
                     f"{v.get('traceback', 0)} | {v.get('mixed', 0)} | {v.get('bad message', 0)} |")
    rss = r["rss"]
    scope = "each mutant's own peak (VmHWM reset before it)" if rss["per_mutant"] else "the process's running peak"
    lines += ["", f"Memory ({scope}, imports included): highest peak {rss['peak_mib']} MiB ({rss['peak_at']}); "
                  f"bound {rss['bound_mib']} MiB, mutants over it: {rss['mutants_over_bound']}; largest rise over "
                  f"one mutant: {rss['largest_rise_mib']} MiB ({rss['largest_rise_at']}).", "",
              f"Slowest mutant: {r['slowest_s']} s ({r['slowest_at']}).", ""]
    if r["escapes"]:
        lines += ["Exceptions that escaped: " + "; ".join(
            f"{reader}: " + ", ".join(f"{k} {v}" for k, v in sorted(e.items(), key=lambda x: -x[1]))
            for reader, e in r["escapes"].items()) + ".", ""]
    if r["examples"]:
        lines += ["First examples of each failure:", ""]
        for key, ex in r["examples"].items():
            lines.append(f"- **{key}**")
            lines += [f"  - {e}" for e in ex]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", type=int, default=60, help="mutants per seed file and mutation (default 60)")
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--tag", default="current", help="name of the results files")
    ap.add_argument("--rss-bound", type=float, default=512.0, help="stated peak-RSS bound in MiB")
    args = ap.parse_args()
    t = time.perf_counter()
    c, meta = run(args.cases, args.seed, args.rss_bound)
    r = report(c, meta, args.tag, time.perf_counter() - t)
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / f"{args.tag}.json").write_text(json.dumps(r, indent=1) + "\n")
    text = markdown(r)
    (OUT / f"{args.tag}.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
