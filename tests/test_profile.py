"""Profile loader: the shipped profiles load; each kind of bad file gives one clear error."""
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from heliflight.cli import main
from heliflight.profile import PROFILE_DIR, ProfileError, load_profile

SHIPPED = PROFILE_DIR / "xcell60_wang2019.yaml"


def test_shipped_profiles_load():
    for path in sorted(PROFILE_DIR.glob("*.yaml")):
        prof = load_profile(path)
        assert prof.controllers, path
        assert prof.linear_model is not None, f"{path}: every airframe needs a seed-000 linear model"


def test_xcell60_values_match_the_paper():
    p = load_profile("xcell60_wang2019")
    assert p.physics.mass_kg == 8.2
    assert list(p.physics.inertia_kg_m2) == [0.18, 0.34, 0.28]
    assert p.physics.b_matrix_1_s2[0][2] == 1689.5 and p.physics.b_matrix_1_s2[1][1] == 894.5
    assert p.gains("bbs-gpio").k_omega1.tolist() == [13.0, 14.0]
    assert list(p.gains("bbs-gpio").gpio_gains["d4"]) == [11, 53, 134, 188, 140, 43]


def _write_variant(tmp_path: Path, mutate) -> Path:
    raw = yaml.safe_load(SHIPPED.read_text())
    mutate(raw)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


CASES = {
    "missing key": (lambda r: r["physics"].pop("mass_kg"), ["missing key 'physics.mass_kg'", "a number in"]),
    "wrong type": (lambda r: r["physics"].__setitem__("mass_kg", "heavy"), ["'physics.mass_kg'", "expected a number", "'heavy'"]),
    "out of range": (lambda r: r["physics"].__setitem__("mass_kg", -3.0), ["'physics.mass_kg'", "[0.1, 500]", "-3.0"]),
    "unknown key": (lambda r: r["physics"].__setitem__("mass_lb", 18), ["unknown key 'physics.mass_lb'", "allowed here"]),
    "bad matrix shape": (lambda r: r["physics"].__setitem__("a_matrix_1_s", [[1, 2], [3, 4]]), ["'physics.a_matrix_1_s'", "3x3"]),
    "bad gain": (lambda r: r["controllers"]["bbs-gpio"].__setitem__("k_z", -1), ["'controllers.bbs-gpio.k_z'", "[0, 1000]"]),
    "unknown controller": (lambda r: r["controllers"].__setitem__("pid", {}), ["unknown key 'controllers.pid'"]),
    "bad enum": (lambda r: r["actuators"].__setitem__("swashplate", "H4"), ["'actuators.swashplate'", "H3-120"]),
    "limits inverted": (lambda r: r["limits"].update(input_min_rad=[0.0, -0.1, -0.1, -0.1], input_max_rad=[0.0, 0.1, 0.1, 0.1]),
                        ["'limits'", "below"]),
    "boolean as number": (lambda r: r["physics"].__setitem__("z_w_1_s", True), ["'physics.z_w_1_s'"]),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_profile_gives_clear_error(tmp_path, case):
    mutate, fragments = CASES[case]
    path = _write_variant(tmp_path, mutate)
    with pytest.raises(ProfileError) as exc:
        load_profile(path)
    msg = str(exc.value)
    assert str(path) in msg
    for frag in fragments:
        assert frag in msg, msg


def test_invalid_yaml_and_missing_file(tmp_path):
    bad = tmp_path / "broken.yaml"
    bad.write_text("physics: [1, 2\n")
    with pytest.raises(ProfileError, match=r"broken.yaml: not valid YAML at line"):
        load_profile(bad)
    with pytest.raises(ProfileError, match="cannot read profile"):
        load_profile(tmp_path / "nope.yaml")


def test_cli_reports_profile_error_without_traceback(tmp_path, capsys):
    path = _write_variant(tmp_path, lambda r: r["physics"].__setitem__("mass_kg", 0))
    assert main(["sim", "--airframe", str(path), "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert "physics.mass_kg" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_cli_subprocess_bad_profile(tmp_path):
    path = _write_variant(tmp_path, lambda r: r.pop("limits"))
    out = subprocess.run([sys.executable, "-m", "heliflight", "sim", "--airframe", str(path)],
                         capture_output=True, text=True, cwd=Path(__file__).parent.parent)
    assert out.returncode == 2
    assert "missing key 'limits'" in out.stderr and "Traceback" not in out.stderr


def test_registry_owns_the_laws_and_loading_a_profile_imports_none():
    """The law registry holds every law's gain schema as data: validating a profile imports no
    law module (no registration side effects, no import circle through heliflight.control)."""
    code = ("import sys, heliflight.profile as p; p.load_profile('xcell60_wang2019'); "
            "print(sorted(m for m in sys.modules if m.startswith('heliflight.control')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                         cwd=str(Path(__file__).resolve().parent.parent), check=True).stdout
    assert out.strip() == "['heliflight.control', 'heliflight.control.registry']"
    from heliflight.control.registry import CONTROLLER_SCHEMAS, FACTORIES, LAWS

    assert set(LAWS) == set(FACTORIES) == set(CONTROLLER_SCHEMAS) == {"bbs-gpio", "bbs-do", "aflc", "aadrc", "zouhuo", "ppc", "rateloop"}
