"""The fusion: section of the system YAML."""
import math

import pytest

from mls.config import system_from_dict
from mls_fusion.params import FUSION_SCHEMA, FusionConfigError, fusion_defaults, params_from_system

BASE = {"gnss": {"antenna_lever_arm_m": [0.1, 0.0, 0.5], "baseline_body_m": [0.0, -0.9, 0.0]},
        "imu": {"gyro_arw_deg_rth": 0.25, "bias_correlation_time_s": 120.0},
        "magnetometer": {"declination_deg": 2.5}}


def system(fusion=None):
    d = dict(BASE)
    if fusion is not None:
        d["fusion"] = fusion
    return system_from_dict(d, "test.yaml")


def test_defaults_come_from_imu_section_and_geometry():
    p = params_from_system(system())
    assert p.gyro_arw == pytest.approx(math.radians(0.25) / 60.0)
    assert p.bias_tau == 120.0
    assert p.accel_vrw == pytest.approx(0.03 / 60.0)            # imu.* default (ADIS16488 class)
    assert p.gyro_bias_init == pytest.approx(math.radians(5.0) / 3600)
    assert list(p.lever_arm) == [0.1, 0.0, 0.5] and list(p.baseline_body) == [0.0, -0.9, 0.0]
    assert p.declination == pytest.approx(math.radians(2.5))
    assert p.output_period_ns == 10_000_000 and p.output_lag_ns == 0 and p.rtk_sigma_h == 0.01


def test_overrides_and_every_quantity_has_a_unit():
    p = params_from_system(system({"output_lag_s": 0.25, "imu": {"gyro_arw_deg_rth": 0.5}, "mag": {"sigma_deg": 8.0}}))
    assert p.output_lag_ns == 250_000_000 and p.gyro_arw == pytest.approx(math.radians(0.5) / 60)
    assert p.mag_sigma == pytest.approx(math.radians(8.0))

    def leaves(d, path=""):
        for k, v in d.items():
            if isinstance(v, dict):
                yield from leaves(v, path + k + ".")
            else:
                yield path + k, v
    for key, f in leaves(FUSION_SCHEMA):
        if f.kind != "bool":
            assert "_" in key.split(".")[-1], key
    assert fusion_defaults()["zupt"]["window_s"] == 0.4


@pytest.mark.parametrize("doc, words", [
    ({"output_lag_ms": 100}, ["output_lag_ms", "wrong unit", "output_lag_s"]),
    ({"imu": {"gyro_arw": 0.3}}, ["fusion.imu.gyro_arw"]),
    ({"rtk": {"sigma_h_m": -1.0}}, ["sigma_h_m", "minimum"]),
    ({"output_period_s": 0.003}, ["output_period_s"]),
    ({"history_s": "1 s"}, ["history_s", "units belong in the key"]),
])
def test_bad_section_names_the_key(doc, words):
    with pytest.raises(FusionConfigError) as ei:
        params_from_system(system(doc))
    msg = str(ei.value)
    assert "test.yaml" in msg
    for w in words:
        assert w in msg
