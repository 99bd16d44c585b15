"""``cvtinfer analyze`` end to end on real files of ../shared/data/real (skipped when absent)."""

import json
import os
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cvtinfer.cli import app

REAL = Path(os.environ.get("CVTINFER_REAL_DATA", Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "real"))
FILES = {
    "armengol2023_mdck/scripts/Example/Image.tif": "raw",  # RGB composite, junctions in green
    "forsys/examples/data/in_vivo/t_0.tif": "skeleton",  # RGB 0/255 skeleton with a frame
    "epitools/sample_data/8bitDataset/test_image-projected-segmented.tif": "labels",  # no background
}

pytestmark = [
    pytest.mark.realdata,
    pytest.mark.skipif(not REAL.is_dir(), reason=f"real data not found at {REAL}"),
]


def test_batch_of_real_files_runs_end_to_end(tmp_path):
    paths = [REAL / f for f in FILES]
    for p in paths:
        if not p.is_file():
            pytest.skip(f"missing {p}")
    args = [str(p) for p in paths] + ["--no-infer", "--out", str(tmp_path)]
    cmd = ["analyze", *args] if len(app.registered_commands) > 1 else args
    res = CliRunner().invoke(app, cmd)
    assert res.exit_code == 0, res.output
    for p, kind in zip(paths, FILES.values()):
        doc = json.loads((tmp_path / f"{p.stem}.json").read_text())
        assert doc["kind"] == kind, (p.name, doc["kind_reason"])
        assert doc["observables"]["n_cells"] >= 20
        assert 3.6 < doc["observables"]["mean_p"] < 4.6
        assert (tmp_path / f"{p.stem}_overlay.png").stat().st_size > 10_000
