"""Tests of fjcal.fishtank: FISHTank parameter files in, validated case files out (no LAMMPS).

The parameter files under tests/data/fishtank/ are written by hand in FISHTank's syntax: one set
with the values of Itasca's 2D flat-jointed example material (fistPkg25 MatGen-FlatJointed), one
with the paper's Rewan case (Tsang et al. 2023, Tables 3 and 5) in PFC 6/7 style. Expected values
are worked out by hand from those numbers.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import pytest

from fjcal.cli import main
from fjcal.config import load_case
from fjcal.fishtank import FishtankError, import_fishtank, read_fish
from fjcal.fishtank.loading import NOMINAL_JOINTS
from fjcal.fishtank.material import ASSUMED_POROSITY

DATA = Path(__file__).resolve().parent / "data" / "fishtank"
ROOT = Path(__file__).resolve().parents[1]
CASTLEGATE = [
    DATA / "castlegate" / f
    for f in ("mpParams.p2dat", "mvParams.p2dat", "ctParams.p2dat", "ttParams.p2dat")
]
REWAN = [DATA / "rewan" / "rewan-fj.p2dat"]


def star_t_crit(
    r: float,
    rho: float,
    emod: float,
    kappa: float,
    lam: float,
    wall_factor: float,
    n: int = NOMINAL_JOINTS,
) -> float:
    """t_crit of a disc of radius r joined to n equal discs, plus one platen (closed form).

    Per joint kn = E/(2r), A = 2 lam r: translational (kn + ks) A = E lam (1 + 1/kappa);
    rotational kn (2 lam r)^3/12 + ks A r^2 = E lam r^2 (lam^2/3 + 1/kappa); the platen adds
    2 wall_factor E to the translational sum (t = 1 m).
    """
    m = rho * math.pi * r * r
    k_tr = n * emod * lam * (1 + 1 / kappa) + 2 * wall_factor * emod
    k_rot = n * emod * lam * r * r * (lam * lam / 3 + 1 / kappa)
    return min(math.sqrt(m / k_tr), math.sqrt(0.5 * m * r * r / k_rot))


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


MINIMAL = """\
def setMat
  cm_matType = 3
  cm_densityVal = 2650.0
  cm_Dlo(1) = 1.0e-3
  cm_Dup(1) = 2.0e-3
  pk_Pm = 1.0e5
  fjm_B_frac = 1.0
  fjm_emod = 5.0e9
  fjm_krat = 2.0
  mv_W = 0.03
  mv_H = 0.06
end
@setMat
"""


# ------------------------------------------------------------------------------ Itasca's example


def test_castlegate_example_converts_and_round_trips(tmp_path: Path) -> None:
    out = tmp_path / "castlegate.yaml"
    imported = import_fishtank(CASTLEGATE, out)
    case = imported.case
    assert load_case(out) == case  # the written file reads back to the same case
    assert case.name == "SS_FlatJointed2D" and case.seed == 10000  # pk_seed unset: FISHTank's
    p, m, lo = case.packing, case.micro, case.loading
    # D_avg = (1.6 + 2.4)/2 = 2.0 mm in a 50 mm vessel: R = 25, D_max/D_min = 1.5
    assert (p.width, p.height, p.resolution) == (0.05, 0.05, 25)
    assert p.d_ratio == pytest.approx(1.5, rel=1e-12)
    assert p.d_min == pytest.approx(1.6e-3, rel=1e-12)
    # bulk density 1960 with cm_densityCode 1 -> grain density 1960 / (1 - n)
    assert p.density == pytest.approx(1960.0 / (1.0 - ASSUMED_POROSITY), rel=1e-11)
    assert (p.sigma0, p.sigma0_tol, p.cloud_porosity) == (30e6, 0.01, 0.08)
    assert p.bcn is None and p.gap_ratio == 0.0  # joints where grains touch (fjm_igap = 0)
    assert (p.nr, p.rmul, p.slit_fraction, p.gapped_fraction) == (2, 1.0, 0.0, 0.0)
    assert p.pack_modulus == 1.5e9  # lnm_emod: FISHTank packs with the linear group
    assert (m.emod, m.kratio, m.ten, m.coh, m.fa, m.fric, m.strength_cov) == (
        3.0e9,
        1.5,
        1.0e6,
        20.0e6,
        0.0,
        0.4,
        0.0,
    )
    assert lo.damping == 0.7 and lo.platen_modulus_factor == 1.0  # mv_emod = fjm_emod
    assert lo.post_peak_drop == 0.2  # ct_loadFac = 0.8 (unconfined, ct_testType 1)
    t_crit = star_t_crit(0.8e-3, 1960.0 / (1.0 - ASSUMED_POROSITY), 3.0e9, 1.5, 1.0, 1.0)
    assert t_crit == pytest.approx(3.654e-7, rel=1e-3)
    assert lo.step_strain == pytest.approx(0.05 * t_crit, rel=1e-3)  # ct_eRate x t_crit


def test_castlegate_lists_what_it_does_not_reproduce(tmp_path: Path) -> None:
    out = tmp_path / "castlegate.yaml"
    imported = import_fishtank(CASTLEGATE, out)
    not_reproduced = {n.parameter for n in imported.not_reproduced}
    assert {"lnm_emod", "lnm_krat", "lnm_fric", "ct_Pc", "tt_tg", "fjm_trackMS"} <= not_reproduced
    assert imported.unknown == ()
    skipped = [s.source.text for s in imported.skipped]
    assert "@_mpCheckAllParams" in skipped and "history nstep 10" in skipped
    assert any(s.startswith("@msBoxDefine") for s in skipped)
    text = out.read_text()
    assert "# Understood, not reproduced by fjcal:" in text and "lnm_krat = 1.5" in text
    assert "history add id=101 fish mv_wsd (ctParams.p2dat:" in text
    # every key of the case has a comment naming its source or saying it is fjcal's default
    body = [line for line in text.splitlines() if line.startswith("  ")]
    assert body and all(" # " in line for line in body)
    assert "fjm_emod = 3.0e9 (mpParams.p2dat:" in text


# ------------------------------------------------------------------------------ the paper's case


def test_rewan_case_matches_the_paper_case_file(tmp_path: Path) -> None:
    out = tmp_path / "rewan.yaml"
    imported = import_fishtank(REWAN, out)
    case, paper = imported.case, load_case(ROOT / "inputs" / "rewan.yaml")
    assert load_case(out) == case
    assert case.name == "rewan-table5" and case.seed == 20230607
    mine, theirs = case.packing.to_dict(), paper.packing.to_dict()
    assert mine.pop("bcn") is None and theirs.pop("bcn") == 10.0  # gap-driven, as FISHTank
    assert mine == pytest.approx(theirs, rel=1e-12)  # W, H, R = 20, ratio 2, g_i = 0.18 D_avg, ...
    for key in ("emod", "kratio", "ten", "coh", "fa", "strength_cov"):
        assert getattr(case.micro, key) == pytest.approx(getattr(paper.micro, key), rel=1e-12)
    assert case.micro.fric == pytest.approx(paper.micro.fric, rel=1e-3)  # 0.527 = tan 27.8 deg
    assert case.loading.platen_modulus_factor == 1.15 and case.loading.damping == 0.7
    assert case.loading.post_peak_drop == 0.2
    r_min = 0.5 * 1.8e-3  # D_min = 2 D_avg / 3
    expected = 0.02 * star_t_crit(r_min, 2650.0, 10.2e9, 2.84, 0.58, 1.15)
    assert case.loading.step_strain == pytest.approx(expected, rel=1e-3)
    # the file's helper variable is not a FISHTank parameter: listed, not dropped
    assert [n.parameter for n in imported.unknown] == ["rw_Davg"]
    assert "rw_Davg = 0.0027 (rewan-fj.p2dat:15)" in out.read_text()
    assert "mp_CNb = 10.0" in out.read_text()


# ------------------------------------------------------------------------------ FISH syntax


def test_fish_syntax_forms(tmp_path: Path) -> None:
    f = write(
        tmp_path,
        "forms.p2dat",
        """\
; comment line
def early                          ; defined, called below
  fjm_ten_m = 2.0e6 ; trailing comment
  fjm_coh_m = 3 * fjm_ten_m        ; arithmetic on a variable set before
  cm_matName = 'a;b'               ; a semicolon inside a string is not a comment
end
define neverCalled
  fjm_fa = 30.0
end
@early
[fjm_Nr = 4] [fjm_G_frac = 0.25]
fjm_G_m = 1.0e-5 ...
     + 1.0e-5                      ; continued line
fjm_rmulVal = 0.5
fjm_rmulVal = 0.6                  ; the last assignment wins
FJM_KRAT = 2 ^ 2 / 2               ; integer arithmetic, case-insensitive name
""",
    )
    values = read_fish([f]).values
    assert values["fjm_coh_m"].value == 6.0e6
    assert values["cm_matname"].value == "a;b"
    assert values["fjm_nr"].value == 4 and isinstance(values["fjm_nr"].value, int)
    assert values["fjm_g_m"].value == pytest.approx(2.0e-5)
    assert values["fjm_rmulval"].value == 0.6 and values["fjm_rmulval"].source.line == 15
    assert values["fjm_krat"].value == 2 and values["fjm_krat"].name == "FJM_KRAT"
    assert "fjm_fa" not in values  # its function is never called
    skipped = read_fish([f]).skipped
    assert any("never call" in s.reason and s.source.text.startswith("fjm_fa") for s in skipped)


def test_conversion_details(tmp_path: Path) -> None:
    f = write(
        tmp_path,
        "mat.p2dat",
        MINIMAL
        + """\
[fjm_G_frac = 0.1] [fjm_B_frac = 0.7] [fjm_G_m = 2e-5] [fjm_igap = 0.25e-3]
[fjm_ten_m = 4e6] [fjm_ten_sd = 0.4e6] [fjm_coh_m = 1e7] [fjm_coh_sd = 2e6]
[fjm_rmulCode = 2] [cm_Dmult = 1.2] [xyz_unknown = 3] [fjm_G_sd = 1e-6]
""",
    )
    imported = import_fishtank([f], tmp_path / "case.yaml")
    p, m = imported.case.packing, imported.case.micro
    # D_avg = 1.2 x (1 + 2)/2 = 1.8 mm; min(W, H)/D_avg = 16.67 -> R = 17, D_avg = 30/17 mm
    assert p.resolution == 17 and p.d_ratio == 2.0
    # lengths of the microstructure keep their ratio to D_avg (g_i/D_avg as in FISHTank)
    assert p.gap_ratio == pytest.approx(0.25e-3 / 1.8e-3, rel=1e-11)
    assert p.gap0_mean == pytest.approx(2e-5 * (0.03 / 17) / 1.8e-3, rel=1e-11)
    assert p.slit_fraction == pytest.approx(0.2, rel=1e-12) and p.gapped_fraction == 0.1
    assert p.bcn is None and p.rmul == 1.0  # rmulVal unset: FISHTank's 1.0
    assert m.strength_cov == pytest.approx(0.1)  # the tensile CoV; the cohesion's is 0.2
    notes = {n.parameter: n.text for n in imported.not_reproduced}
    assert "fjm_coh_sd" in notes and "0.2" in notes["fjm_coh_sd"]
    assert "fjm_rmulCode" in notes and "fj_radius" in notes["fjm_rmulCode"]
    assert "pk_procCode" in notes  # unset: FISHTank's default is boundary contraction
    assert "fjm_G_sd" in notes and "refuses gap0_sd > 0" in notes["fjm_G_sd"]
    assert [n.parameter for n in imported.unknown] == ["xyz_unknown"]
    converted = " ".join(n.text for n in imported.converted)
    assert "rounded to 17" in converted
    assert imported.case.loading.damping == 0.0  # FISHTank's default when unset
    assert imported.case.loading.step_strain == 1.1e-8  # no rate in the files: fjcal default


# ------------------------------------------------------------------------------ bad input


@pytest.mark.parametrize(
    ("extra", "line", "expect"),
    [
        ("[fjm_krat = -1.5]", 14, "fjm_krat = -1.5 -> micro.kratio = -1.5: must be > 0"),
        ("[fjm_emod = 'stiff']", 14, "fjm_emod = 'stiff': must be a number"),
        ("[fjm_emod = vector(1, 2)]", 14, "fjm_emod: right-hand side"),
        ("[fjm_fa = 95]", 14, "micro.fa = 95.0: must be in [0, 90)"),
        ("[cm_matType = 2]", 14, "cm_matType = 2: not a flat-jointed material"),
        ("[fjm_rmulVal = 1.2]", 14, "packing.rmul = 1.2: must be in (0, 1]"),
        ("[cm_nSD = 2]", 14, "cm_nSD = 2: fjcal packs one uniform size distribution"),
        ("[mv_emod = 1e9]", 14, "loading.platen_modulus_factor = 0.2: must be in [1, 2]"),
    ],
)
def test_bad_values_name_file_line_and_parameter(tmp_path: Path, extra, line, expect) -> None:
    f = write(tmp_path, "bad.p2dat", MINIMAL + extra + "\n")
    with pytest.raises(FishtankError) as info:
        import_fishtank([f], tmp_path / "case.yaml")
    message = str(info.value)
    assert message.startswith(f"{f}:{line}: ") and expect in message
    assert "\n" not in message
    assert not (tmp_path / "case.yaml").exists()


def test_missing_and_unreadable(tmp_path: Path) -> None:
    f = write(tmp_path, "no-vessel.p2dat", MINIMAL.replace("  mv_W = 0.03\n", ""))
    with pytest.raises(FishtankError, match=r"no-vessel.p2dat: mv_W is not set"):
        import_fishtank([f], tmp_path / "case.yaml")
    f = write(
        tmp_path,
        "flow.p2dat",
        MINIMAL + "def check\n  if fjm_emod > 1 then\n    fjm_emod = 1\n  end_if\nend\n@check\n",
    )
    with pytest.raises(FishtankError, match=r"flow.p2dat:15: 'if' in function check"):
        import_fishtank([f], tmp_path / "case.yaml")
    f = write(tmp_path, "open.p2dat", "def setMat\n  fjm_emod = 1e9\n")
    with pytest.raises(FishtankError, match=r"open.p2dat:1: function setMat has no 'end'"):
        import_fishtank([f], tmp_path / "case.yaml")
    with pytest.raises(FishtankError, match="file not found"):
        import_fishtank([tmp_path / "none.p2dat"], tmp_path / "case.yaml")


def test_existing_output_is_kept_without_force(tmp_path: Path) -> None:
    out = write(tmp_path, "case.yaml", "keep me\n")
    with pytest.raises(FishtankError, match="exists; use --force"):
        import_fishtank(CASTLEGATE, out)
    assert out.read_text() == "keep me\n"
    import_fishtank(CASTLEGATE, out, force=True)
    assert load_case(out).name == "SS_FlatJointed2D"


# ------------------------------------------------------------------------------ command line


def test_cli(tmp_path: Path, caplog: pytest.LogCaptureFixture, capsys) -> None:
    out = tmp_path / "rewan.yaml"
    caplog.set_level(logging.INFO)
    assert main(["import-fishtank", *map(str, REWAN), "--out", str(out)]) == 0
    assert load_case(out).packing.rmul == 0.58
    assert any(
        "not understood" in r.getMessage() and "rw_Davg" in r.getMessage()
        for r in caplog.records
        if r.levelno == logging.WARNING
    )
    caplog.clear()
    assert main(["import-fishtank", *map(str, REWAN), "--out", str(out)]) == 2
    errors = [r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR]
    assert len(errors) == 1 and "exists; use --force" in errors[0]
    bad = write(tmp_path, "bad.p2dat", MINIMAL + "[fjm_krat = 0]\n")
    caplog.clear()
    assert main(["import-fishtank", str(bad), "--out", str(tmp_path / "x.yaml")]) == 2
    errors = [r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR]
    assert len(errors) == 1 and f"{bad}:14: fjm_krat = 0" in errors[0]
