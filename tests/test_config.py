"""Tests of fjcal.config: the case-file schema, its validation and the YAML cases in inputs/."""

from __future__ import annotations

import copy
import logging
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
import yaml

from fjcal.config import (
    CalibrationSettings,
    Case,
    CaseError,
    Loading,
    Micro,
    Packing,
    Targets,
    case_from_dict,
    dump_micro,
    load_case,
    load_micro,
)
from fjcal.lammps_input import micro_to_bond_coeff

INPUTS = Path(__file__).resolve().parents[1] / "inputs"
REWAN = INPUTS / "rewan.yaml"
QUICK = INPUTS / "rewan-quick.yaml"


def _write(tmp_path: Path, text: str, name: str = "case.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# --------------------------------------------------------------------------------------------
# The shipped cases


def test_rewan_case_matches_paper_tables() -> None:
    case = load_case(REWAN)
    assert case.name == "rewan"
    assert case.source == REWAN
    p, m, t = case.packing, case.micro, case.targets
    # Table 3 (W chosen, H/W = 2)
    assert (p.width, p.height, p.resolution, p.d_ratio) == (0.054, 0.108, 20, 2.0)
    assert p.sigma0 == 100e3
    assert (p.bcn, p.nr, p.gap_ratio, p.rmul) == (10.0, 2, 0.18, 0.58)
    assert (p.slit_fraction, p.gapped_fraction) == (0.0, 0.0)
    assert p.density == 2650.0
    # Table 5
    assert (m.emod, m.kratio, m.ten, m.coh, m.fa) == (10.20e9, 2.84, 4.47e6, 14.28e6, 42.97)
    assert m.phi_g == pytest.approx(27.8, abs=1e-12)
    assert m.fric == pytest.approx(0.52724, abs=1e-5)  # tan 27.8 deg; the paper prints mu = 0.53
    assert m.strength_cov == 0.0 and m.ten_sd == 0.0 and m.coh_sd == 0.0
    # Table 4 (already downgraded)
    assert (t.E, t.nu, t.sigma_t, t.sigma_c, t.phi, t.phi_j) == (
        9.70e9,
        0.190,
        3.00e6,
        32.40e6,
        54.70,
        27.8,
    )
    assert t.lab_values is False
    eff = t.effective()
    assert eff["ratio"] == pytest.approx(10.80, abs=0.005)  # Table 4: sigma_c/|sigma_t| = 10.80
    assert case.calibration.tolerance == 0.03
    assert case.loading.step_strain == 1.1e-8


def test_schema_defaults_are_the_rewan_case() -> None:
    """Every section omitted gives the Rewan values of inputs/rewan.yaml, but for how the shipped
    case calibrates: its coarse-to-fine levels and its replicates (the schema's defaults are one
    level on one packing, the calibration as it was before ensembles)."""
    rewan = load_case(REWAN)
    plain = replace(rewan, calibration=replace(rewan.calibration, levels=(), replicates=1))
    assert case_from_dict({"name": "rewan"}) == plain


def test_levels_round_trip_and_give_each_level_its_case() -> None:
    from fjcal.config import Level

    data = {
        "name": "t",
        "calibration": {
            "replicates": 3,
            "levels": [
                {
                    "resolution": 10,
                    "step_strain": "1e-7",
                    "tolerance": 0.05,
                    "replicates": 1,
                    "sample_every": 100,
                    "triaxial_post_peak_drop": 0.2,
                },
                {"resolution": 20, "step_strain": 1.1e-8, "tolerance": 0.03},
            ],
        },
    }
    case = case_from_dict(data)
    assert case.calibration.levels == (
        Level(10, 1.0e-7, 0.05, replicates=1, sample_every=100, triaxial_post_peak_drop=0.2),
        Level(20, 1.1e-8, 0.03),
    )
    assert case_from_dict(case.to_dict()) == case
    coarse = case.level_case(case.calibration.levels[0])
    assert (
        coarse.packing.resolution,
        coarse.loading.step_strain,
        coarse.loading.sample_every,
        coarse.loading.triaxial_post_peak_drop,
        coarse.calibration.tolerance,
        coarse.calibration.replicates,
    ) == (10, 1.0e-7, 100, 0.2, 0.05, 1)
    assert coarse.calibration.levels == () and coarse.replicate_seeds() == (20230607,)
    fine = case.level_case(case.calibration.levels[1])
    assert fine == replace(case, calibration=replace(case.calibration, levels=()))
    assert fine.replicate_seeds() == (20230607, 20230608, 20230609)
    assert fine.verification_seeds() == (20231607, 20231608, 20231609)


@pytest.mark.parametrize(
    ("path", "resolution", "d_avg", "d_min", "d_max"),
    [
        # Eq 1: 0.054/20 = 2.7 mm; Eq 2: 2*2.7/(1+2) = 1.8 mm; Eq 3: 2*1.8 = 3.6 mm
        (REWAN, 20, 2.7e-3, 1.8e-3, 3.6e-3),
        # R = 10: 5.4 mm, 3.6 mm, 7.2 mm
        (QUICK, 10, 5.4e-3, 3.6e-3, 7.2e-3),
    ],
)
def test_derived_diameters_eqs_1_to_3(
    path: Path, resolution: int, d_avg: float, d_min: float, d_max: float
) -> None:
    p = load_case(path).packing
    assert p.resolution == resolution
    assert p.d_avg == pytest.approx(d_avg, rel=1e-12)
    assert p.d_min == pytest.approx(d_min, rel=1e-12)
    assert p.d_max == pytest.approx(d_max, rel=1e-12)


def test_diameters_use_the_smaller_side() -> None:
    p = Packing(width=0.2, height=0.1, resolution=25, d_ratio=1.5)
    assert p.d_avg == pytest.approx(0.004)  # min(W, H)/R = 0.1/25
    assert p.d_min == pytest.approx(0.0032)  # 2*0.004/2.5
    assert p.d_max == pytest.approx(0.0048)  # 1.5*0.0032


def test_quick_preset_departs_only_where_commented() -> None:
    full, quick = load_case(REWAN), load_case(QUICK)
    assert quick.name == "rewan-quick"
    assert quick.micro == full.micro
    assert quick.targets == full.targets
    assert quick.packing.resolution in (8, 10)
    assert quick.loading.step_strain > full.loading.step_strain
    assert quick.loading.triaxial_stages == 3
    assert quick.calibration.tolerance == 0.05
    assert quick.calibration.outer_iterations == full.calibration.outer_iterations
    assert quick.calibration.method == "secant" and full.calibration.method == "bisect"
    assert quick.calibration.max_iterations == 6
    # everything else in packing is the paper's
    assert quick.packing.to_dict() | {"resolution": 20} == full.packing.to_dict()


@pytest.mark.parametrize("path", [REWAN, QUICK])
def test_to_dict_round_trips(path: Path, tmp_path: Path) -> None:
    case = load_case(path)
    data = case.to_dict()
    assert case_from_dict(data) == case
    assert case_from_dict(copy.deepcopy(data)).to_dict() == data
    # plain types only: safe_dump works and the file reads back equal, floats exactly
    out = _write(tmp_path, yaml.safe_dump(data, sort_keys=False))
    again = load_case(out)
    assert again == case
    assert again.micro.fric == case.micro.fric
    assert again.source == out


def test_to_dict_writes_fric_not_phi_g() -> None:
    data = load_case(REWAN).to_dict()
    assert "phi_g" not in data["micro"]
    assert data["micro"]["fric"] == pytest.approx(math.tan(math.radians(27.8)), rel=1e-15)
    assert "source" not in data


# --------------------------------------------------------------------------------------------
# Numbers as PyYAML reads them


def test_yaml_1e5_without_dot_is_accepted_as_float(tmp_path: Path) -> None:
    # PyYAML (YAML 1.1) reads `1e5` and `4e6` as strings
    assert yaml.safe_load("x: 1e5")["x"] == "1e5"
    text = "name: t\npacking:\n  sigma0: 1e5\nmicro:\n  ten: 4e6\n  coh: '12e6'\n  phi_g: 3e1\n"
    case = load_case(_write(tmp_path, text))
    assert case.packing.sigma0 == 100000.0
    assert isinstance(case.packing.sigma0, float)
    assert case.micro.ten == 4.0e6
    assert case.micro.coh == 12.0e6
    assert case.micro.fric == pytest.approx(1 / math.sqrt(3), rel=1e-14)  # tan 30 deg


def test_integers_are_accepted_for_float_fields() -> None:
    m = case_from_dict({"name": "t", "micro": {"emod": 10_000_000_000, "fa": 40}}).micro
    assert m.emod == 1e10 and isinstance(m.emod, float)
    assert m.fa == 40.0 and isinstance(m.fa, float)


def test_bcn_may_be_null() -> None:
    p = case_from_dict({"name": "t", "packing": {"bcn": None}}).packing
    assert p.bcn is None


def test_empty_section_means_defaults() -> None:
    assert case_from_dict({"name": "t", "micro": None}).micro == Micro()


# --------------------------------------------------------------------------------------------
# Bad input: every class names the key path and the value

_BAD: list[tuple[str, dict[str, Any], str, str]] = [
    # (id, case-file mapping without `name`, key path, value as shown)
    ("negative", {"micro": {"kratio": -1.0}}, "micro.kratio", "-1.0"),
    ("negative-int", {"packing": {"resolution": -3}}, "packing.resolution", "-3"),
    ("below-min-int", {"packing": {"resolution": 3}}, "packing.resolution", "3"),
    ("float-for-int", {"packing": {"resolution": 20.5}}, "packing.resolution", "20.5"),
    ("bool-for-int", {"packing": {"resolution": True}}, "packing.resolution", "True"),
    ("str-for-int", {"packing": {"nr": "2"}}, "packing.nr", "'2'"),
    ("str-for-float", {"packing": {"width": "wide"}}, "packing.width", "'wide'"),
    ("zero-width", {"packing": {"width": 0}}, "packing.width", "0"),
    ("rmul-above-1", {"packing": {"rmul": 1.5}}, "packing.rmul", "1.5"),
    ("rmul-zero", {"packing": {"rmul": 0.0}}, "packing.rmul", "0.0"),
    ("sigma0-tol", {"packing": {"sigma0_tol": 0.6}}, "packing.sigma0_tol", "0.6"),
    ("porosity", {"packing": {"cloud_porosity": 0.5}}, "packing.cloud_porosity", "0.5"),
    ("d-ratio", {"packing": {"d_ratio": 0.9}}, "packing.d_ratio", "0.9"),
    ("nr-zero", {"packing": {"nr": 0}}, "packing.nr", "0"),
    ("slit-one", {"packing": {"slit_fraction": 1.0}}, "packing.slit_fraction", "1.0"),
    (
        "fractions-sum",
        {"packing": {"slit_fraction": 0.6, "gapped_fraction": 0.5}},
        "packing.gapped_fraction",
        "0.5",
    ),
    ("bcn-negative", {"packing": {"bcn": -1.0}}, "packing.bcn", "-1.0"),
    ("gap-negative", {"packing": {"gap0_sd": -1e-6}}, "packing.gap0_sd", "-1e-06"),
    ("fa-90", {"micro": {"fa": 90.0}}, "micro.fa", "90.0"),
    ("fric-negative", {"micro": {"fric": -0.1}}, "micro.fric", "-0.1"),
    ("phi-g-95", {"micro": {"phi_g": 95.0}}, "micro.phi_g", "95.0"),
    ("phi-g-str", {"micro": {"phi_g": "steep"}}, "micro.phi_g", "'steep'"),
    ("ten-negative", {"micro": {"ten": -1.0}}, "micro.ten", "-1.0"),
    ("cov-negative", {"micro": {"strength_cov": -0.1}}, "micro.strength_cov", "-0.1"),
    ("nan", {"micro": {"emod": float("nan")}}, "micro.emod", "nan"),
    ("nan-string", {"micro": {"emod": "nan"}}, "micro.emod", "nan"),
    ("inf", {"micro": {"coh": float("inf")}}, "micro.coh", "inf"),
    ("bool-for-float", {"micro": {"emod": True}}, "micro.emod", "True"),
    ("list-for-float", {"micro": {"emod": [1.0, 2.0]}}, "micro.emod", "[1.0, 2.0]"),
    ("null-for-float", {"micro": {"emod": None}}, "micro.emod", "None"),
    ("nu-half", {"targets": {"nu": 0.5}}, "targets.nu", "0.5"),
    (
        "sigma-c-below-t",
        {"targets": {"sigma_c": 2.0e6, "sigma_t": 3.0e6}},
        "targets.sigma_c",
        "2000000.0",
    ),
    ("lab-values-str", {"targets": {"lab_values": "maybe"}}, "targets.lab_values", "'maybe'"),
    ("lab-values-int", {"targets": {"lab_values": 1}}, "targets.lab_values", "1"),
    ("reduction-zero", {"targets": {"reduction": 0.0}}, "targets.reduction", "0.0"),
    ("phi-zero", {"targets": {"phi": 0.0}}, "targets.phi", "0.0"),
    ("damping-one", {"loading": {"damping": 1.0}}, "loading.damping", "1.0"),
    ("platen", {"loading": {"platen_modulus_factor": 0.9}}, "loading.platen_modulus_factor", "0.9"),
    ("sample-every", {"loading": {"sample_every": 0}}, "loading.sample_every", "0"),
    ("stages", {"loading": {"triaxial_stages": 1}}, "loading.triaxial_stages", "1"),
    ("step-strain", {"loading": {"step_strain": 0.0}}, "loading.step_strain", "0.0"),
    (
        "tri-drop",
        {"loading": {"triaxial_post_peak_drop": 1.0}},
        "loading.triaxial_post_peak_drop",
        "1.0",
    ),
    ("method", {"calibration": {"method": "newton"}}, "calibration.method", "'newton'"),
    ("tolerance", {"calibration": {"tolerance": 0.5}}, "calibration.tolerance", "0.5"),
    ("max-iter", {"calibration": {"max_iterations": 2}}, "calibration.max_iterations", "2"),
    ("outer-iter", {"calibration": {"outer_iterations": 0}}, "calibration.outer_iterations", "0"),
    ("initial-ten", {"calibration": {"initial_ten": -5.0}}, "calibration.initial_ten", "-5.0"),
    ("replicates-zero", {"calibration": {"replicates": 0}}, "calibration.replicates", "0"),
    (
        "verify-negative",
        {"calibration": {"verify_replicates": -1}},
        "calibration.verify_replicates",
        "-1",
    ),
    ("levels-not-list", {"calibration": {"levels": 5}}, "calibration.levels", "5"),
    ("levels-empty", {"calibration": {"levels": []}}, "calibration.levels", "[]"),
    (
        "levels-coarser",
        {
            "calibration": {
                "levels": [
                    {"resolution": 20, "step_strain": 1.1e-8, "tolerance": 0.03},
                    {"resolution": 10, "step_strain": 1.1e-8, "tolerance": 0.03},
                ]
            }
        },
        "calibration.levels[1].resolution",
        "10",
    ),
    (
        "levels-faster",
        {
            "calibration": {
                "levels": [
                    {"resolution": 10, "step_strain": 1.0e-8, "tolerance": 0.05},
                    {"resolution": 20, "step_strain": 1.1e-8, "tolerance": 0.03},
                ]
            }
        },
        "calibration.levels[1].step_strain",
        "1.1e-08",
    ),
    (
        "levels-looser",
        {
            "calibration": {
                "levels": [
                    {"resolution": 10, "step_strain": 1.0e-7, "tolerance": 0.02},
                    {"resolution": 20, "step_strain": 1.1e-8, "tolerance": 0.03},
                ]
            }
        },
        "calibration.levels[1].tolerance",
        "0.03",
    ),
    (
        "levels-missing-key",
        {"calibration": {"levels": [{"resolution": 10, "tolerance": 0.05}]}},
        "calibration.levels[0].step_strain",
        "required key is missing",
    ),
    (
        "levels-unknown-key",
        {
            "calibration": {
                "levels": [{"resolution": 10, "step_strain": 1.0e-7, "tolerance": 0.05, "rate": 2}]
            }
        },
        "calibration.levels[0].rate",
        "2",
    ),
    (
        "levels-bad-value",
        {
            "calibration": {
                "levels": [
                    {"resolution": 10, "step_strain": 1.0e-7, "tolerance": 0.05, "replicates": 0}
                ]
            }
        },
        "calibration.levels[0].replicates",
        "0",
    ),
    (
        "levels-last-not-the-case",
        {"calibration": {"levels": [{"resolution": 10, "step_strain": 1.0e-7, "tolerance": 0.05}]}},
        "calibration.levels[0].resolution",
        "must equal packing.resolution = 20",
    ),
    (
        "levels-repeat",
        {
            "calibration": {
                "levels": [
                    {"resolution": 20, "step_strain": 1.1e-8, "tolerance": 0.03},
                    {"resolution": 20, "step_strain": 1.1e-8, "tolerance": 0.03},
                ]
            }
        },
        "calibration.levels[1]",
        "repeats calibration.levels[0]",
    ),
    ("fast-zero", {"loading": {"fast_factor": 0}}, "loading.fast_factor", "0"),
    ("fast-big", {"loading": {"fast_factor": 32.0}}, "loading.fast_factor", "32.0"),
    ("fast-slow", {"loading": {"fast_factor": 0.5}}, "loading.fast_factor", "0.5"),
    (
        "fast-cracks",
        {"loading": {"fast_crack_fraction": 0.0}},
        "loading.fast_crack_fraction",
        "0.0",
    ),
    ("ranks-per-test", {"parallel": {"ranks_per_test": 0}}, "parallel.ranks_per_test", "0"),
    (
        "ranks-per-test-float",
        {"parallel": {"ranks_per_test": 1.5}},
        "parallel.ranks_per_test",
        "1.5",
    ),
    ("seed-negative", {"seed": -1}, "seed", "-1"),
    ("seed-str", {"seed": "abc"}, "seed", "'abc'"),
    ("unknown-micro", {"micro": {"kratoi": 2.0}}, "micro.kratoi", "2.0"),
    ("unknown-packing", {"packing": {"radius": 1.0}}, "packing.radius", "1.0"),
    ("unknown-top", {"mikro": {}}, "mikro", "{}"),
    ("both-fric-phi-g", {"micro": {"fric": 0.53, "phi_g": 27.8}}, "micro.phi_g", "27.8"),
    ("section-not-mapping", {"micro": 5}, "micro", "5"),
]


@pytest.mark.parametrize(("data", "key", "shown"), [c[1:] for c in _BAD], ids=[c[0] for c in _BAD])
def test_bad_input_names_key_and_value(data: dict[str, Any], key: str, shown: str) -> None:
    with pytest.raises(CaseError) as info:
        case_from_dict({"name": "t", **data})
    message = str(info.value)
    assert key in message
    assert shown in message
    assert info.value.key == key


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (
            {"micro": {"kratio": -1.0}},
            "micro.kratio = -1.0: must be > 0 (kn/ks, dimensionless)",
        ),
        (
            {"packing": {"resolution": -3}},
            "packing.resolution = -3: must be an integer >= 4 (particles across the width)",
        ),
        (
            {"micro": {"fa": 90.0}},
            "micro.fa = 90.0: must be in [0, 90) (deg, bond friction angle phi_b)",
        ),
        (
            {"micro": {"emod": "abc"}},
            "micro.emod = 'abc': must be a finite number > 0 (Pa, bond effective modulus E_c)",
        ),
        (
            {"packing": {"rmul": 1.5}},
            "packing.rmul = 1.5: must be in (0, 1] (lambda, radius multiplier)",
        ),
    ],
)
def test_error_message_states_range_and_units(data: dict[str, Any], message: str) -> None:
    with pytest.raises(CaseError) as info:
        case_from_dict({"name": "t", **data})
    assert str(info.value) == message


def test_unknown_key_lists_allowed_keys() -> None:
    with pytest.raises(CaseError) as info:
        case_from_dict({"name": "t", "micro": {"kratoi": 2.0}})
    message = str(info.value)
    for key in ("emod", "kratio", "ten", "coh", "fa", "fric", "phi_g", "strength_cov"):
        assert key in message


def test_missing_name() -> None:
    with pytest.raises(CaseError, match=r"^name: required key is missing"):
        case_from_dict({"micro": {}})


@pytest.mark.parametrize("name", ["", 5, None, "a b", "../up"])
def test_bad_name(name: object) -> None:
    with pytest.raises(CaseError, match=r"^name = "):
        case_from_dict({"name": name})


def test_error_is_a_value_error() -> None:
    assert issubclass(CaseError, ValueError)


def test_dataclasses_validate_on_direct_construction() -> None:
    with pytest.raises(CaseError, match=r"micro\.kratio = 0\.0"):
        Micro(kratio=0.0)
    with pytest.raises(CaseError, match=r"packing\.resolution = 3"):
        Packing(resolution=3)
    with pytest.raises(CaseError, match=r"targets\.nu = -0\.1"):
        Targets(nu=-0.1)
    with pytest.raises(CaseError, match=r"loading\.sample_every = 0"):
        Loading(sample_every=0)
    with pytest.raises(CaseError, match=r"calibration\.method = 'ga'"):
        CalibrationSettings(method="ga")
    with pytest.raises(CaseError, match=r"^micro = "):
        Case(name="t", micro={"emod": 1e9})  # type: ignore[arg-type]
    # a numeric string is only converted when read from a case file
    with pytest.raises(CaseError, match=r"micro\.emod = '1e9'"):
        Micro(emod="1e9")  # type: ignore[arg-type]


def test_frozen() -> None:
    m = Micro()
    with pytest.raises(AttributeError):
        m.kratio = 3.0  # type: ignore[misc]


# --------------------------------------------------------------------------------------------
# Files


def test_missing_file_names_path(tmp_path: Path) -> None:
    path = tmp_path / "nope.yaml"
    with pytest.raises(CaseError, match="not found") as info:
        load_case(path)
    assert str(path) in str(info.value)
    with pytest.raises(CaseError, match="not found"):
        load_micro(path)


@pytest.mark.parametrize(
    "text",
    [
        "name: t\nmicro:\n  emod: [1, 2\n",  # unclosed flow sequence
        "name: t\n  micro: 1\n bad",  # bad indentation
        "name: t\nmicro:\n\temod: 1.0\n",  # tab indentation
    ],
)
def test_yaml_syntax_error_names_path(tmp_path: Path, text: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(CaseError, match="YAML syntax error") as info:
        load_case(path)
    assert str(path) in str(info.value)


def test_duplicate_yaml_key_is_an_error(tmp_path: Path) -> None:
    path = _write(tmp_path, "name: t\nmicro:\n  emod: 1.0e9\n  emod: 2.0e9\n")
    with pytest.raises(CaseError, match="duplicate key 'emod'"):
        load_case(path)


def test_empty_file(tmp_path: Path) -> None:
    with pytest.raises(CaseError, match="empty"):
        load_case(_write(tmp_path, "# nothing\n"))


def test_file_errors_carry_path_and_key(tmp_path: Path) -> None:
    path = _write(tmp_path, "name: t\nmicro:\n  kratio: -2.0\n")
    with pytest.raises(CaseError) as info:
        load_case(path)
    assert str(info.value) == f"{path}: micro.kratio = -2.0: must be > 0 (kn/ks, dimensionless)"
    assert info.value.key == "micro.kratio"


@pytest.mark.parametrize(
    "text", ["name: t\nmicro:\n  emod: .nan\n", "name: t\nmicro:\n  emod: .inf\n"]
)
def test_yaml_nan_inf_rejected(tmp_path: Path, text: str) -> None:
    with pytest.raises(CaseError, match=r"micro\.emod = (nan|inf): must be a finite number"):
        load_case(_write(tmp_path, text))


def test_aspect_ratio_warns_but_loads(caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.INFO, logger="fjcal.config"):
        p = Packing(width=0.05, height=0.05)
    assert p.height == 0.05
    # the advice is given once, by the command that loads the case (not on every construction)
    assert [level for level, text in p.advisories() if "H/W" in text] == [logging.WARNING]
    assert not caplog.records


def test_unsupported_gap0_sd_is_rejected_with_the_case() -> None:
    # moved here from the packing tests: the case, not pack(), refuses it
    with pytest.raises(CaseError, match=r"packing\.gap0_sd = 1e-06.*not supported") as info:
        Packing(gapped_fraction=0.1, gap0_mean=1e-5, gap0_sd=1e-6)
    assert info.value.key == "packing.gap0_sd" and "must be 0 (m" in str(info.value)


# --------------------------------------------------------------------------------------------
# Targets


def test_effective_applies_reduction_to_lab_values() -> None:
    t = Targets(E=10e9, nu=0.2, sigma_t=4e6, sigma_c=40e6, phi=50.0, lab_values=True)
    eff = t.effective()
    assert set(eff) == {"E", "nu", "sigma_t", "sigma_c", "phi", "ratio"}
    assert eff["E"] == pytest.approx(8e9)
    assert eff["sigma_t"] == pytest.approx(3.2e6)
    assert eff["sigma_c"] == pytest.approx(32e6)
    assert eff["nu"] == 0.2
    assert eff["phi"] == 50.0
    assert eff["ratio"] == pytest.approx(10.0)


def test_effective_custom_reduction() -> None:
    t = Targets(E=10e9, sigma_t=4e6, sigma_c=40e6, lab_values=True, reduction=0.5)
    eff = t.effective()
    assert (eff["E"], eff["sigma_t"], eff["sigma_c"]) == pytest.approx((5e9, 2e6, 20e6))


def test_effective_without_lab_values_is_unchanged() -> None:
    t = Targets(E=10e9, sigma_t=4e6, sigma_c=40e6, lab_values=False, reduction=0.5)
    eff = t.effective()
    assert (eff["E"], eff["sigma_t"], eff["sigma_c"]) == (10e9, 4e6, 40e6)


# --------------------------------------------------------------------------------------------
# Micro: replace, phi_g, load/dump


def test_micro_replace_validates_and_copies() -> None:
    m = Micro()
    m2 = m.replace(kratio=3.5, ten=5e6)
    assert (m2.kratio, m2.ten) == (3.5, 5e6)
    assert m.kratio == 2.84  # original untouched
    assert m2.replace(kratio=2.84, ten=4.47e6) == m
    assert m.replace(phi_g=30.0).fric == pytest.approx(0.5773502691896257, rel=1e-14)
    assert m.replace(phi_g=45.0).phi_g == pytest.approx(45.0, abs=1e-12)
    with pytest.raises(CaseError, match=r"micro\.kratio = -1"):
        m.replace(kratio=-1)
    with pytest.raises(CaseError, match=r"micro\.bogus"):
        m.replace(bogus=1.0)
    with pytest.raises(CaseError, match=r"micro\.phi_g"):
        m.replace(fric=0.5, phi_g=20.0)


def test_micro_strength_sd() -> None:
    m = Micro(ten=4e6, coh=12e6, strength_cov=0.25)
    assert m.ten_sd == pytest.approx(1e6)
    assert m.coh_sd == pytest.approx(3e6)
    assert Micro(fric=1.0).phi_g == pytest.approx(45.0)


def test_load_micro_from_full_case_file() -> None:
    assert load_micro(REWAN) == load_case(REWAN).micro


def test_load_micro_from_case_without_micro_section(tmp_path: Path) -> None:
    assert load_micro(_write(tmp_path, "name: t\nseed: 3\n")) == Micro()


def test_load_micro_from_micro_mapping(tmp_path: Path) -> None:
    text = (
        "# calibrated by fjcal\n"
        "iterations: 17\n"
        "micro:\n  emod: 1.0e10\n  kratio: 2.5\n  ten: 4e6\n  coh: 12.0e6\n"
        "  fa: 40\n  fric: 0.5\n  strength_cov: 0.1\n"
    )
    m = load_micro(_write(tmp_path, text))
    assert m == Micro(emod=1e10, kratio=2.5, ten=4e6, coh=12e6, fa=40.0, fric=0.5, strength_cov=0.1)


def test_load_micro_from_bare_mapping(tmp_path: Path) -> None:
    m = load_micro(_write(tmp_path, "emod: 9.0e9\nkratio: 3.0\nphi_g: 45\n"))
    assert (m.emod, m.kratio) == (9e9, 3.0)
    assert m.fric == pytest.approx(1.0, rel=1e-14)
    assert m.ten == Micro().ten  # unspecified keys take the defaults


def test_load_micro_errors_name_key_and_file(tmp_path: Path) -> None:
    path = _write(tmp_path, "emod: 9.0e9\nkratoi: 3.0\n")
    with pytest.raises(CaseError, match=r"micro\.kratoi = 3\.0: unknown key") as info:
        load_micro(path)
    assert str(path) in str(info.value)
    with pytest.raises(CaseError, match=r"micro\.ten = -1\.0"):
        load_micro(_write(tmp_path, "micro:\n  ten: -1.0\n", "m.yaml"))


def test_dump_micro_round_trips(tmp_path: Path) -> None:
    m = Micro(
        emod=1.234567890123e10,
        kratio=2.0 / 3.0,
        ten=4.1e6,
        coh=1.1e-3,
        fa=42.97,
        fric=math.tan(math.radians(27.8)),
        strength_cov=0.1,
    )
    path = dump_micro(m, tmp_path / "micro.yaml")
    assert path == tmp_path / "micro.yaml"
    back = load_micro(path)
    assert back == m  # exact equality of every float
    assert "micro" in yaml.safe_load(path.read_text())


# --------------------------------------------------------------------------------------------
# bond_coeff text


def test_micro_to_bond_coeff_text() -> None:
    m = Micro(emod=1e10, kratio=2.5, ten=4e6, coh=12e6, fa=40.0, fric=0.5, strength_cov=0.25)
    p = Packing(rmul=0.5)
    assert micro_to_bond_coeff(m, p) == (
        "emod 10000000000.0 kratio 2.5 ten 4000000.0 ten_sd 1000000.0 coh 12000000.0 "
        "coh_sd 3000000.0 fa 40.0 fric 0.5 rmul 0.5"
    )


def test_micro_to_bond_coeff_is_exact_for_rewan() -> None:
    case = load_case(REWAN)
    words = micro_to_bond_coeff(case.micro, case.packing).split()
    keys, values = words[0::2], [float(v) for v in words[1::2]]
    assert keys == ["emod", "kratio", "ten", "ten_sd", "coh", "coh_sd", "fa", "fric", "rmul"]
    expected = [10.2e9, 2.84, 4.47e6, 0.0, 14.28e6, 0.0, 42.97, case.micro.fric, 0.58]
    assert values == expected  # exact round trip through the text
    assert words[words.index("rmul") + 1] == "0.58"  # repr: shortest exact text
