"""Input files: unit-mistake checks, YAML anchors and aliases, what --micro accepts (issue 9).

Every check of :mod:`fjcal.plausibility` is tried with the unit mistake it is for (an error:
the file is refused naming the key) or with an implausible but possible value (a one-line
warning), and with its escape hatch (``unchecked: [name]``).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
import yaml

from fjcal.config import (
    CaseError,
    Micro,
    Packing,
    Targets,
    case_from_dict,
    load_case,
    load_micro,
    load_micro_source,
)
from fjcal.plausibility import CHECKS, check_micro, check_packing, check_targets

REWAN = Path(__file__).resolve().parents[1] / "inputs" / "rewan.yaml"


def _file(tmp_path: Path, data, name: str = "case.yaml") -> Path:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return path


def _case(section: str, key: str, value, **top) -> dict:
    return {"name": "t", section: {key: value}, **top}


# (section, key, value, check, error, words in the message)
UNIT_MISTAKES = [
    ("micro", "emod", 10.2, "micro.emod", True, "GPa written as Pa"),
    ("micro", "emod", 10.2e3, "micro.emod", True, "GPa written as Pa"),
    ("micro", "emod", 5.0e11, "micro.emod", False, "unusual"),
    ("micro", "emod", 5.0e13, "micro.emod", True, "impossible"),
    ("micro", "ten", 4.47e9, "micro.ten", True, "micro.emod / micro.ten = 2.28"),
    ("micro", "ten", 4.47, "micro.ten", False, "ten in MPa written as Pa"),
    ("micro", "coh", 5.0e9, "micro.coh", True, "micro.emod / micro.coh"),
    ("micro", "fa", 0.75, "micro.fa", False, "radians written as degrees"),
    ("packing", "density", 2.65, "packing.density", True, "g/cm^3 written as kg/m^3"),
    ("packing", "density", 800.0, "packing.density", False, "unusual"),
    ("packing", "density", 2.65e6, "packing.density", True, "impossible"),
    ("packing", "sigma0", 0.1, "packing.sigma0", True, "sigma0 in MPa or kPa written as Pa"),
    ("packing", "sigma0", 500.0, "packing.sigma0", False, "unusual"),
    ("packing", "sigma0", 5.0e8, "packing.sigma0", True, "impossible"),
    ("packing", "height", 108.0, "packing.aspect", True, "different units"),
    ("packing", "height", 0.3, "packing.aspect", False, "unusual"),
    ("targets", "E", 9.7, "targets.E", True, "GPa written as Pa"),
    ("targets", "E", 5.0e11, "targets.E", False, "unusual"),
    ("targets", "sigma_t", 3.0, "targets.sigma_t", True, "sigma_t in MPa written as Pa"),
    ("targets", "sigma_t", 0.3e6, "targets.sigma_t", False, "unusual"),
    ("targets", "phi", 0.95, "targets.phi", False, "radians written as degrees"),
]


@pytest.mark.parametrize(
    ("section", "key", "value", "check", "error", "says"),
    UNIT_MISTAKES,
    ids=[f"{s}.{k}={v:g}" for s, k, v, *_ in UNIT_MISTAKES],
)
def test_unit_mistakes_are_caught(tmp_path: Path, section, key, value, check, error, says) -> None:
    path = _file(tmp_path, _case(section, key, value))
    hatch = f"add {check} to the file's unchecked: list"
    if error:
        with pytest.raises(CaseError) as info:
            load_case(path)
        text = str(info.value)
        assert text.startswith(f"{path}: ") and says in text, text
        assert info.value.key == check and hatch in text
    else:
        warnings = [t for _, t in load_case(path).advisories() if hatch in t]
        assert len(warnings) == 1 and says in warnings[0], load_case(path).advisories()
    # the escape hatch: waiving the checks that fire (one mistake may fire a ratio check too)
    fired = sorted({f.check for f in case_from_dict(_case(section, key, value)).findings()})
    assert check in fired
    waived = load_case(_file(tmp_path, _case(section, key, value, unchecked=fired), "w.yaml"))
    assert not [t for _, t in waived.advisories() if "unchecked" in t]  # silent
    assert waived.unchecked == tuple(fired)


def test_sigma_c_in_mpa_with_every_other_value_right(tmp_path: Path) -> None:
    targets = {"E": 9.7e9, "nu": 0.19, "sigma_t": 3.0, "sigma_c": 32.4, "phi": 54.7}
    with pytest.raises(
        CaseError,
        match=r"targets\.E / targets\.sigma_c = 2\.99e\+08 is "
        r"impossible.*sigma_c in MPa written as Pa",
    ):
        load_case(_file(tmp_path, {"name": "t", "targets": targets}))


def test_a_width_in_mm_is_only_a_warning(tmp_path: Path) -> None:
    """The model has no length scale: a 54 m specimen gives the same macro-properties at the
    same resolution, so a size is never an error."""
    case = load_case(_file(tmp_path, {"name": "t", "packing": {"width": 54.0, "height": 108.0}}))
    texts = [t for _, t in case.advisories() if "packing.width" in t]
    assert len(texts) == 1 and "mm written as m" in texts[0]


def test_bond_modulus_far_from_target_modulus_is_a_warning(tmp_path: Path) -> None:
    case = load_case(
        _file(tmp_path, {"name": "t", "micro": {"emod": 2e11}, "targets": {"E": 9.7e9}})
    )
    assert any("micro.emod / targets.E = 20.6" in t for _, t in case.advisories())
    default_targets = load_case(_file(tmp_path, {"name": "t", "micro": {"emod": 2e11}}, "d.yaml"))
    assert not any("targets.E" in t for _, t in default_targets.advisories())


def test_shipped_cases_pass_every_check() -> None:
    for path in sorted(REWAN.parent.glob("*.yaml")):
        case = load_case(path)
        assert not case.findings(), (path, case.findings())


def test_the_checks_are_silent_on_the_defaults() -> None:
    assert check_micro(Micro()) == check_packing(Packing()) == check_targets(Targets()) == []


def test_unchecked_must_name_known_checks(tmp_path: Path) -> None:
    with pytest.raises(
        CaseError,
        match=r"unchecked = 'packing.densty': not a plausibility "
        r"check \(allowed: micro\.emod",
    ):
        load_case(_file(tmp_path, {"name": "t", "unchecked": ["packing.densty"]}))
    assert set(CHECKS) >= {"packing.density", "targets.sigma_c", "micro.emod"}


def test_unchecked_round_trips_and_is_not_part_of_equality() -> None:
    case = case_from_dict({"name": "t", "unchecked": ["packing.density"]})
    assert case.to_dict()["unchecked"] == ["packing.density"]
    assert case_from_dict(case.to_dict()) == case == case_from_dict({"name": "t"})
    assert "unchecked" not in case_from_dict({"name": "t"}).to_dict()


def test_micro_files_are_checked_too(tmp_path: Path) -> None:
    path = _file(tmp_path, {"micro": {"emod": 10.2, "ten": 4e6}}, "micro.yaml")
    with pytest.raises(CaseError, match=r"micro\.yaml: micro\.emod = 10\.2 Pa is impossible"):
        load_micro(path)
    waived = _file(
        tmp_path,
        {"micro": {"emod": 10.2, "ten": 0.0, "coh": 0.0}, "unchecked": ["micro.emod"]},
        "w.yaml",
    )
    assert load_micro(waived).emod == 10.2
    soft = load_micro_source(_file(tmp_path, {"micro": {"ten": 4.47}}, "soft.yaml"))
    assert len(soft.warnings) == 1 and "MPa written as Pa" in soft.warnings[0]


# ------------------------------------------------------------------------ YAML anchors/aliases


def test_a_billion_laughs_file_is_refused_at_once(tmp_path: Path) -> None:
    """Nine levels of nine aliases expand to 9^9 = 387 million strings; refused while
    parsing, before anything is expanded, with a message of one short line."""
    lines = ["name: t", "a: &a [x, x, x, x, x, x, x, x, x]"]
    lines += [
        f"{c}: &{c} [" + ", ".join([f"*{p}"] * 9) + "]"
        for p, c in zip("abcdefgh", "bcdefghi", strict=True)
    ]
    path = _file(tmp_path, "\n".join(lines) + "\n")
    start = time.monotonic()
    for load in (load_case, load_micro):
        with pytest.raises(CaseError) as info:
            load(path)
        assert "anchor &a is not allowed" in str(info.value) and len(str(info.value)) < 300
    assert time.monotonic() - start < 1.0


@pytest.mark.parametrize(
    "text", ["name: &n t\n", "name: t\nmicro: &m {emod: 1e10}\n", "name: t\nx: &x 1\nseed: *x\n"]
)
def test_anchors_and_aliases_are_refused(tmp_path: Path, text: str) -> None:
    with pytest.raises(CaseError, match=r"YAML anchor &\w is not allowed .*\(line \d+, column"):
        load_case(_file(tmp_path, text))


def test_an_alias_without_anchor_is_refused_too(tmp_path: Path) -> None:
    with pytest.raises(CaseError, match=r"YAML alias \*nowhere is not allowed .*line 2"):
        load_case(_file(tmp_path, "name: t\nseed: *nowhere\n"))


def test_error_messages_cut_long_values(tmp_path: Path) -> None:
    path = _file(tmp_path, {"name": "t", "micro": {"emod": list(range(5000))}})
    with pytest.raises(CaseError) as info:
        load_case(path)
    assert len(str(info.value)) < 400 and "characters)" in str(info.value)


def test_yaml_errors_are_one_line(tmp_path: Path) -> None:
    for text in (
        "name: t\nmicro:\n  emod: [1, 2\n",
        "name: t\n  micro: 1\n bad",
        "name: t\nmicro:\n\temod: 1.0\n",
    ):
        with pytest.raises(CaseError) as info:
            load_case(_file(tmp_path, text))
        assert "\n" not in str(info.value) and "(line " in str(info.value)


def test_files_that_are_no_yaml(tmp_path: Path) -> None:
    (tmp_path / "b.yaml").write_bytes(b"\xff\xfe\x00binary")
    with pytest.raises(CaseError, match="not a text file"):
        load_case(tmp_path / "b.yaml")
    (tmp_path / "big.yaml").write_text("name: t\n" + " " * (2 << 20))
    with pytest.raises(CaseError, match="too large"):
        load_case(tmp_path / "big.yaml")
    with pytest.raises(CaseError, match="is a directory"):
        load_micro(tmp_path)
    (tmp_path / "deep.yaml").write_text("name: t\nx: " + "[" * 3000 + "]" * 3000 + "\n")
    with pytest.raises(CaseError, match=r"deep.yaml"):
        load_case(tmp_path / "deep.yaml")


# --------------------------------------------------------------------- what --micro accepts


def test_micro_source_tells_case_files_from_micro_files(tmp_path: Path) -> None:
    case = load_micro_source(REWAN)
    assert case.case is not None and case.micro == load_case(REWAN).micro
    micro = load_micro_source(_file(tmp_path, {"micro": {"emod": 1.2e10}}, "m.yaml"))
    assert micro.case is None and micro.micro.emod == 1.2e10
    bare = load_micro_source(_file(tmp_path, {"emod": 1.2e10, "kratio": 2.0}, "b.yaml"))
    assert bare.case is None and bare.micro.kratio == 2.0


@pytest.mark.parametrize(
    ("data", "says"),
    [
        (
            {"n_particles": 4, "walls": {}, "files": {}, "micro": {"emod": 1e10}},
            "specimen description",
        ),
        (
            {"test": "ucs", "success": True, "reason": "", "micro": {"emod": 1e10}},
            "lab-test result",
        ),
        ({"converged": True, "errors": {}, "micro": {"emod": 1e10}}, "calibration summary"),
        ({"micro": None}, "micro: is empty"),
        ({"micro": {}}, "micro: is empty"),
        ({"colour": "red"}, "holds no micro-properties"),
        (
            {"name": "t", "loading": {"step_strian": 1e-7}, "micro": {"emod": 1e10}},
            "loading.step_strian",
        ),
        ({"micro": {"emod": 1e10}, "packing": {"width": 1}}, "name: required"),
        ([1, 2], "not a mapping"),
    ],
    ids=[
        "specimen.json",
        "result.json",
        "calibration.json",
        "micro-null",
        "micro-empty",
        "no-keys",
        "case-typo",
        "case-section-typo",
        "list",
    ],
)
def test_micro_source_refuses(tmp_path: Path, data, says) -> None:
    path = tmp_path / "x.json"
    path.write_text(json.dumps(data))
    with pytest.raises(CaseError, match=says) as info:
        load_micro_source(path)
    assert str(info.value).startswith(f"{path}: ")
