import pytest
import yaml

from interfaces.firmware_params import INT32, REAL32, SPECS
from vehicle_fw.params import ParamError, ParameterStore, load_file


def test_every_name_fits_mavlink_and_every_default_is_within_its_bounds():
    for spec in SPECS:
        assert len(spec.name) <= 16
        assert spec.check(spec.default) is None, spec.name


def test_bad_parameter_files_name_the_file_the_key_and_the_expectation(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("VEH_MASS: heavy\nNOT_A_PARAM: 1\n")
    with pytest.raises(ParamError) as err:
        load_file(f)
    text = str(err.value)
    assert str(f) in text and "VEH_MASS" in text and "expected a number" in text and "NOT_A_PARAM" in text
    f.write_text("VEH_MASS: -1\n")
    with pytest.raises(ParamError, match="VEH_MASS must be within"):
        ParameterStore(load_file(f))


def test_set_refuses_wrong_types_and_out_of_range_values_and_changes_nothing():
    store = ParameterStore()
    assert "INT32" in store.set("L1_EN", 0.0, REAL32)
    assert store.get_int("L1_EN") == 1
    assert "within" in store.set("ATT_KR", -3.0, REAL32)
    assert store["ATT_KR"] == 2.0
    assert store.set("L1_EN", 0, INT32) is None and store.get_int("L1_EN") == 0


def test_values_persist_across_restarts(tmp_path):
    path = tmp_path / "params.yaml"
    store = ParameterStore(persist_path=path)
    assert store.set("ATT_KR", 3.5, REAL32) is None
    assert yaml.safe_load(path.read_text())["ATT_KR"] == 3.5
    assert ParameterStore(persist_path=path)["ATT_KR"] == 3.5
