"""Regenerate the numbers the docs quote from the code's output, so they cannot drift.

Blocks between ``<!-- generated:NAME -->`` and ``<!-- /generated -->`` in README.md and
docs/*.md are rewritten from a fresh run of the shipped sample through the shipped library:

* ``quickstart``: the README's one-line result of the quick start;
* ``inference-table``: the inference table ``cvtinfer analyze`` prints for the sample;
* ``pinned``: the same with the sample's pixel size and reference area.

    python benchmarks/docs_numbers.py            # rewrite the blocks
    python benchmarks/docs_numbers.py --check    # exit 1 if a block is out of date (the tests run this)
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BLOCK = re.compile(r"(<!-- generated:(?P<name>[\w-]+) -->)(?P<body>.*?)(<!-- /generated -->)", re.S)


def _q(q: dict, nd: int = 3) -> str:
    return f"{q['value']:.{nd}f} [{q['low']:.{nd}f}, {q['high']:.{nd}f}]"


def compute() -> dict[str, str]:
    """The text of every generated block, from the code as it is."""
    from typer.testing import CliRunner

    import cvtinfer
    import cvtinfer.sample_data as samples
    from cvtinfer.cli import app

    raw = samples.path("synthetic_raw.tif")
    truth = json.loads(samples.path("synthetic_truth.json").read_text())
    inf = cvtinfer.analyze(raw, scene="static").inference
    pinned = cvtinfer.analyze(raw, scene="static", pixel_size=truth["pixel_size_um"],
                              reference_area=truth["reference_area_um2"]).inference
    out = CliRunner().invoke(app, ["analyze", str(raw), "--no-plot"]).stdout
    lines = out.splitlines()
    start = next(i for i, l in enumerate(lines) if l.startswith("inference (scene"))
    end = next(i for i in range(start, len(lines)) if lines[i].startswith("└"))
    table = "\n".join(l.rstrip() for l in lines[start:end + 1])
    return {
        "quickstart": f"it reports `e = {_q(inf['e'])}`, `p0 = {inf['p0']['value']:.2f}`, {inf['phase']}",
        "inference-table": f"\n```\n{table}\n```\n",
        "pinned": f"`e = {_q(pinned['e'])}` (pinned by the area) and `p0 = {_q(pinned['p0'])}`",
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only report blocks that are out of date")
    args = ap.parse_args()
    fresh = compute()
    stale = []
    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        text = doc.read_text()

        def repl(m):
            name = m["name"]
            if name not in fresh:
                raise SystemExit(f"{doc.name}: unknown generated block {name!r}")
            if m["body"] != fresh[name]:
                stale.append(f"{doc.relative_to(ROOT)}: {name}")
            return m.group(1) + fresh[name] + m.group(4)

        new = BLOCK.sub(repl, text)
        if not args.check and new != text:
            doc.write_text(new)
    for s in stale:
        print(("out of date: " if args.check else "updated: ") + s)
    return 1 if (args.check and stale) else 0


if __name__ == "__main__":
    sys.exit(main())
