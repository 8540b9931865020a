"""System YAML validation: defaults, and one clear error per kind of mistake, naming the key."""
import pytest

from mls.config import ConfigError, default_system_path, load_system, parse_system

BASE = "gnss:\n  antenna_lever_arm_m: [0.0, 0.45, 0.35]\n  baseline_body_m: [0.0, -0.9, 0.0]\n"


def test_minimal_file_gets_the_documented_defaults():
    cfg = parse_system(BASE)
    assert cfg["gnss"]["leap_seconds"] == 18 and cfg["gnss"]["datum"] == "WGS84"
    assert cfg["hokuyo"]["scs_phase_s"] == 0.0 and cfg.map_origin is None


@pytest.mark.parametrize("text, message", [
    (BASE + "  baseline_body_mm: [0, 1, 0]\n", "'gnss.baseline_body_mm' has the wrong unit: expected 'baseline_body_m'"),
    (BASE + "  colour: red\n", "unknown key 'gnss.colour'"),
    ("gnss:\n  antenna_lever_arm_m: [0, 0, 0]\n", "missing required key 'gnss.baseline_body_m'"),
    (BASE + "hokuyo:\n  scs_phase_s: .nan\n", "'hokuyo.scs_phase_s': must be a finite number"),
    (BASE + "hokuyo:\n  scs_phase_s: '3 ms'\n", "expected a number, got the text '3 ms'"),
    (BASE + "  leap_seconds: -1\n", "'gnss.leap_seconds': -1 is below the minimum"),
    (BASE + "map:\n  origin: {lat_deg: 91, lon_deg: 0}\n", "'map.origin.lat_deg': 91 is above the maximum"),
    ("gnss: [1, 2\n", "is not valid YAML"),
])
def test_mistakes_are_named(text, message):
    with pytest.raises(ConfigError) as err:
        parse_system(text, "sys.yaml")
    assert message in str(err.value) and "sys.yaml" in str(err.value)


def test_shipped_system_file_is_valid():
    cfg = load_system(default_system_path())
    assert len(cfg["gnss"]["antenna_lever_arm_m"]) == 3


def test_missing_file_is_named(tmp_path):
    with pytest.raises(ConfigError, match="file not found"):
        load_system(tmp_path / "none.yaml")
