"""Bad input raises ValueError with the CLI's message; no GPU adapter raises RuntimeError
with the install hint."""

import json
import pathlib

import pytest

import arsynth
from conftest import cli, config_toml, run_python


def cli_error(tmp_path: pathlib.Path, toml_text: str) -> str:
    config = tmp_path / "cli.toml"
    config.write_text(toml_text)
    r = cli("generate", "--quiet", "--dry-run", "--config", config, check=False)
    assert r.returncode != 0
    return r.stderr


@pytest.mark.parametrize(
    "as_dict,toml_text,reason",
    [
        ({"output": {"max_in_flight": 0}}, "[output]\nmax_in_flight = 0\n", "output.max_in_flight"),
        ({"sequences": {"per_scene": 2, "frams": 3}}, "[sequences]\nper_scene = 2\nframs = 3\n", "frams"),
        ({"placement": {"camera_distance_m": [2.0, 1.0]}}, "[placement]\ncamera_distance_m = [2.0, 1.0]\n", "camera_distance_m"),
    ],
)
def test_a_bad_config_is_a_value_error_with_the_cli_reason(tmp_path, as_dict, toml_text, reason):
    expected = cli_error(tmp_path, toml_text)
    # The CLI's last line of reason (after the config file's name) is in the Python message.
    cli_reason = expected.strip().splitlines()[-1].split(": ")[-1].strip()
    for call in (lambda: arsynth.stream(as_dict), lambda: arsynth.generate(as_dict, out=tmp_path / "out")):
        with pytest.raises(ValueError) as e:
            call()
        assert reason in str(e.value) and cli_reason in str(e.value), f"{e.value}\nthe CLI said: {expected}"
    config = tmp_path / "bad.toml"
    config.write_text(toml_text)
    with pytest.raises(ValueError, match=reason):
        arsynth.stream(config)
    assert not (tmp_path / "out").exists()


def test_a_missing_mesh_is_a_value_error_naming_it(tmp_path):
    missing = tmp_path / "nowhere" / "shoe.glb"
    with pytest.raises(ValueError, match=str(missing)):
        arsynth.stream({"meshes": [{"path": str(missing)}]})
    with pytest.raises(TypeError):
        arsynth.stream(42)


def test_a_folder_that_is_not_a_dataset_is_a_value_error(tmp_path):
    with pytest.raises(ValueError, match="no arsynth dataset"):
        arsynth.open(tmp_path)
    with pytest.raises(ValueError, match="no such dataset folder"):
        arsynth.open(tmp_path / "missing")
    expected = cli("check", tmp_path, check=False).stderr
    assert "no arsynth dataset" in expected


def test_no_gpu_adapter_is_a_runtime_error_with_the_install_hint(tmp_path):
    config = tmp_path / "vulkan.toml"
    config.write_text(config_toml(sequences=1, frames=1, extra='\n[render]\nbackend = "vulkan"\n'))
    script = f"""
import arsynth, json
out = {{}}
try:
    for frame in arsynth.stream({str(config)!r}):
        pass
except RuntimeError as e:
    out["stream"] = str(e)
try:
    arsynth.generate({str(config)!r}, out={str(tmp_path / 'out')!r})
except RuntimeError as e:
    out["generate"] = str(e)
print(json.dumps(out))
"""
    # A Vulkan loader that finds no driver.
    r = run_python(script, env={"VK_ICD_FILENAMES": "/nonexistent/icd.json", "VK_DRIVER_FILES": "/nonexistent/icd.json"})
    assert r.returncode == 0, r.stderr
    said = json.loads(r.stdout.strip().splitlines()[-1])
    for call in ("stream", "generate"):
        assert "no GPU adapter" in said.get(call, "") and "mesa-vulkan-drivers" in said[call], said
    assert not (tmp_path / "out" / "manifest.json").exists()
