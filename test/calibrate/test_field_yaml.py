"""FIELD.yaml validation: bad input is a named error naming the file and key."""
import pytest
import yaml

from mls.schema import SchemaError
from mls_georef.calibrate.field import FieldError, load_field, parse_field

from calibrate_helpers import FIELDS


def test_shipped_fields_load():
    for name in ("paper", "fig6_field1", "fig6_field2"):
        fs = load_field(FIELDS / f"{name}.yaml")
        assert fs.planes and fs.station_names
    paper = load_field(FIELDS / "paper.yaml")
    assert len(paper.planes) == 8 and len(paper.station_names) == 10
    assert all(abs(p.half_w * 2 - 0.6) < 1e-12 and abs(p.half_h * 2 - 0.9) < 1e-12 for p in paper.planes)


def test_unknown_key_and_wrong_unit_are_named(tmp_path):
    doc = yaml.safe_load((FIELDS / "paper.yaml").read_text())
    doc["field"]["sigma"]["laser_d_mm"] = 0.8
    with pytest.raises(SchemaError, match="laser_d"):
        parse_field(doc, "f.yaml")
    doc = yaml.safe_load((FIELDS / "paper.yaml").read_text())
    doc["field"]["planes"][0]["normal"] = [0, 0, 0]
    with pytest.raises(FieldError, match=r"planes\[0\].normal"):
        parse_field(doc, "f.yaml")
    with pytest.raises(SchemaError, match="not found"):
        load_field(tmp_path / "missing.yaml")
