"""End-to-end smoke test of bench/forward_rewan.py at toy size (R = 8, a fast rate, 1 packing).

The bench runs the paper's Table 5 at lambda = 0.58 and 1 through the calibration's lab; here it
runs once, is run again (every test must be read back, none rerun) and then with other settings
into the same directory (refused, exit 2). Three triaxial stages: the Hoek-Brown phi needs three.
"""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TOY = ["--resolution", "8", "--step-strain", "1e-6", "--packings", "1", "--stages", "3"]


def _bench():
    spec = importlib.util.spec_from_file_location(
        "forward_rewan", ROOT / "bench" / "forward_rewan.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while being created
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    return module


def test_summary_statistics() -> None:
    bench = _bench()
    s = bench.summarize([1.0, 2.0, 3.0, math.nan])
    assert s == {"mean": 2.0, "sd": 1.0, "n": 3}
    assert math.isnan(bench.summarize([4.0])["sd"])
    assert bench.packing_seed(20230607, 2) == 20230609
    table = bench.markdown_table(
        {"lambda 1": {k: bench.summarize([bench.TABLE4.get(k, 1.0)]) for k, *_ in bench.COLUMNS}}, 1
    )
    assert "| Table 4 (PFC2D) | - | 9.70 | 0.190 | 3.00 | 32.4 | 10.8 | 54.7 | - | 0.46 |" in table
    assert "| lambda 1 | 1 | 9.70 (+0.0%) |" in table


@pytest.mark.lammps
@pytest.mark.slow
@pytest.mark.requires_plugin
def test_forward_rewan_toy_run_and_resume(tmp_path: Path) -> None:
    bench = _bench()
    out = tmp_path / "table5"
    assert bench.main(["--out", str(out), *TOY]) == 0
    report = json.loads((out / "table5.json").read_text())
    assert report["settings"]["seeds"] == [20230607]
    rows = {label: r[0] for label, r in report["readings"].items()}
    assert len(rows) == 2
    low, one = (rows[k] for k in sorted(rows))  # "lambda 0.58 ...", "lambda 1 ..."
    for row in (low, one):
        assert row["failed"] == {}
        for key in ("E", "nu", "sigma_t", "sigma_c", "ratio", "phi", "m_i"):
            assert math.isfinite(row["macro"][key]), key
    # the joint's stiffness scales with lambda (kn = E*/(R1+R2), area 2 lambda min(R) / N_r):
    # E rises by about 1/0.58 = 1.72 (1.70 at R = 20, issue 11)
    assert 1.4 < one["macro"]["E"] / low["macro"]["E"] < 1.9
    table = (out / "table5.md").read_text()
    assert "1 packing(s) per reading (seeds 20230607)" in table and "| lambda 0.58" in table

    results = [
        p
        for pattern in ("ucs", "tension", "triaxial/stage*")
        for p in sorted(out.glob(f"lambda-*/packing-0/evals/*/{pattern}/result.json"))
    ]
    stamps = {p: p.stat().st_mtime_ns for p in results}
    assert len(stamps) == 2 * (2 + 3)
    assert bench.main(["--out", str(out), *TOY]) == 0  # resumed: everything read back
    assert {p: p.stat().st_mtime_ns for p in results} == stamps
    again = json.loads((out / "table5.json").read_text())
    assert again["summary"] == report["summary"]

    other = [*TOY[:2], "--step-strain", "2e-6", *TOY[4:]]
    assert bench.main(["--out", str(out), *other]) == 2  # other settings: refused
    assert {p: p.stat().st_mtime_ns for p in results} == stamps
