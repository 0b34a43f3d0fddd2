import pytest

from crustflow.config import Config
from crustflow.errors import ConfigError


def test_defaults_are_the_method_constants():
    c = Config()
    assert (c.cell_size_m, c.section_length_m, c.sound_speed_crust_m_s, c.sound_speed_water_m_s) == (0.10, 10.0, 2932.0, 1500.0)
    assert (c.attenuation_db_cm, c.density_kg_m3, c.sample_rate_hz, c.samples_per_ping, c.ping_rate_hz) == (1.266, 1920.0, 2e6, 8192, 20.0)
    assert (c.csd_band_low_hz, c.csd_band_high_hz, c.window_of_influence_m) == (70e3, 300e3, 1.0)
    assert (c.area_error_pct, c.cover_error_pct) == (9.17, 10.0)
    assert c.thickness_error_pct == pytest.approx(6.1, abs=0.01)
    assert c.density_error_pct == pytest.approx(1.9, abs=0.01)


def test_overrides_from_cruise_toml(tmp_path):
    path = tmp_path / "cruise.toml"
    path.write_text('[cruise]\nid = "C1"\n\n[constants]\nsection_length_m = 5.0\ndensity_kg_m3 = 1950\n')
    c = Config.from_toml(path)
    assert c.section_length_m == 5.0 and c.density_kg_m3 == 1950.0 and c.cell_size_m == 0.1


def test_unknown_key_is_an_error_naming_it(tmp_path):
    path = tmp_path / "cruise.toml"
    path.write_text("[constants]\nsection_lenght_m = 5.0\n")
    with pytest.raises(ConfigError, match=r"cruise.toml.*section_lenght_m.*(extra|not permitted)"):
        Config.from_toml(path)


@pytest.mark.parametrize("key,value", [("cell_size_m", 0.0), ("cell_size_m", -1.0), ("density_kg_m3", 1e6),
                                       ("samples_per_ping", 10), ("csd_band_low_hz", 4e5), ("fusion_weights", "mean")])
def test_out_of_range_values_are_errors(key, value):
    with pytest.raises(ConfigError, match=key if key != "csd_band_low_hz" else "csd_band"):
        Config.from_mapping({key: value})


def test_hash_is_stable_and_follows_values():
    a, b = Config(), Config()
    assert a.config_hash() == b.config_hash() and hash(a) == hash(b)
    c = Config.from_mapping({"section_length_m": 12.0})
    assert c.config_hash() != a.config_hash()
    record = c.as_record()
    assert record["config_hash"] == c.config_hash() and record["config"]["section_length_m"] == 12.0
    assert Config.from_mapping(record["config"]) == c


def test_a_copy_with_other_values_has_their_hash():
    # the hash is kept on the object once computed; pydantic's model_copy copies what the object keeps
    a = Config()
    a.config_hash()
    c = a.model_copy(update={"section_length_m": 12.0})
    assert c.config_hash() == Config.from_mapping({"section_length_m": 12.0}).config_hash() != a.config_hash()
    assert "_config_hash" not in c.values() and c == Config.from_mapping({"section_length_m": 12.0})


def test_config_is_immutable():
    with pytest.raises(Exception):
        Config().cell_size_m = 0.2
