#!/usr/bin/env bash
# A new user's path, as CI sees it: build the wheel, install it (not editable) in a fresh venv,
# run every CLI command once from a folder outside the repository, run the tutorial's first
# Python block, and check that no numba cache file lands inside the installed packages (those
# survived `pip uninstall` and shadowed an editable install in 0.1.0).
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
python -m pip wheel --no-deps -q -w "$work/dist" "$repo"
python -m venv "$work/venv"
"$work/venv/bin/python" -m pip install -q "$work/dist"/cvtinfer-*.whl
export PATH="$work/venv/bin:$PATH"
export HOME="$work/home"          # a fresh user: no numba cache, no library cache
unset PYTHONPATH NUMBA_CACHE_DIR
mkdir -p "$HOME" "$work/elsewhere"
cd "$work/elsewhere"
site="$("$work/venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
test "$(python -c 'import cvtinfer, os; print(os.path.dirname(cvtinfer.__file__))')" = "$site/cvtinfer"
cvtinfer --help > /dev/null
sample="$(python -c 'import cvtinfer.sample_data as s; print(s.path("synthetic_raw.tif"))')"
cvtinfer analyze "$sample" --out out/                                  # the README's quick start
test -f out/synthetic_raw.json -a -f out/synthetic_raw_labels.tif -a -f out/synthetic_raw_overlay.png
cvtinfer simulate --p0 3.9 --e 0.1 --cells 64 --seed 1 --out t.npz --render t.tif -q
cvtinfer measure t.npz > t.json
python -c 'import json; assert json.load(open("t.json"))["n_cells"] > 0'
cvtinfer analyze t.tif --no-plot --out out/
cvtinfer calibrate --scene static --p0 3.9 --e 0.1 --seeds 1 --cells 64 --no-fit --no-progress --out lib.csv
test -f lib.csv
python - "$repo/docs/tutorial.md" <<'PY'
import re, sys
text = open(sys.argv[1], encoding="utf-8").read()
block = re.findall(r"```python\n(.*?)```", text, flags=re.S)[0]
exec(compile(block, "tutorial.md, first Python block", "exec"), {})
PY
leftovers="$(find "$site/cvtinfer" "$site/sim" -name '*.nbi' -o -name '*.nbc' | head -5)"
if [ -n "$leftovers" ]; then echo "numba cache files inside site-packages: $leftovers" >&2; exit 1; fi
test -n "$(find "$HOME/.cache/cvtinfer/numba" -name '*.nbi' | head -1)"   # the cache went to the user cache
echo "wheel check: passed (fresh venv, CLI from $work/elsewhere, tutorial block, no cache in site-packages)"
