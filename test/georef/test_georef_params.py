"""georef: section of the system YAML: defaults and errors that name the key."""
import pytest

from mls.config import system_from_dict
from mls_georef.params import GeorefParamsError, georef_params, params_from_system


def test_defaults_and_noise_model():
    p = georef_params(None)
    assert p.range_min_m == 0.1 and p.range_max_m == 30.0
    n = p.noise
    assert n.range_sigma(5.0) == pytest.approx(0.005)
    assert n.range_sigma(10.0) == pytest.approx(0.005)
    assert n.range_sigma(30.0) == pytest.approx(0.005 + 0.0005 * 20)


@pytest.mark.parametrize("section, needle", [
    ({"range_max_km": 30}, "georef.range_max_km"),
    ({"edge_filter": {"jump": 0.1}}, "georef.edge_filter.jump"),
    ({"self_hit": {"shape": "sphere"}}, "georef.self_hit.shape"),
    ({"noise": {"range_sigma_m": float("nan")}}, "georef.noise.range_sigma_m"),
    ({"range_min_m": 5.0, "range_max_m": 2.0}, "georef.range_max_m"),
])
def test_errors_name_the_key(section, needle):
    with pytest.raises(GeorefParamsError) as exc:
        georef_params(section, "system.yaml")
    assert needle in str(exc.value) and "system.yaml" in str(exc.value)


def test_from_system_config():
    sysc = system_from_dict({"gnss": {"antenna_lever_arm_m": [0, 0, 0.5], "baseline_body_m": [0, 0.9, 0]},
                             "georef": {"range_max_m": 25.0, "noise": {"angle_sigma_deg": 0.0}}})
    p = params_from_system(sysc)
    assert p.range_max_m == 25.0 and p.noise.angle_sigma_deg == 0.0
    assert p.replace(**{"edge_filter.enabled": False})["edge_filter"]["enabled"] is False
