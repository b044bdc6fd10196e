"""exo-model: summary, Winter comparison, URDF export, JSON, errors."""

import json

from exo_dynamics.cli import main


def test_summary_all_presets(capsys):
    assert main([]) == 0
    out = capsys.readouterr().out
    for name in ("M01", "M02", "P01", "P02", "P03"):
        assert f"subject {name}" in out


def test_winter_and_json(capsys):
    assert main(["--subject", "P01", "--winter", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [d["name"] for d in data] == ["P01", "P01-winter"]
    assert data[0]["segments"]["l_thigh"]["mass_kg"] == 10.41
    assert abs(data[1]["segments"]["l_thigh"]["mass_kg"] - 7.35) < 1e-9


def test_urdf_export(tmp_path, capsys):
    path = tmp_path / "m.urdf"
    assert main(["--subject", "M01", "--urdf", str(path)]) == 0
    assert path.read_text().startswith('<?xml version="1.0"?>')
    assert "<robot name=\"exo_M01\">" in path.read_text()


def test_errors(capsys):
    assert main(["--subject", "NOPE"]) == 2
    assert "expected one of" in capsys.readouterr().err
    assert main(["--urdf", "x.urdf"]) == 2  # five presets, one URDF
    assert "expected exactly one subject" in capsys.readouterr().err


def test_urdf_to_an_unwritable_path_is_one_line(tmp_path, capsys):
    from exo_dynamics.cli import main

    assert main(["--subject", "M01", "--urdf", str(tmp_path / "no_such_dir" / "m.urdf")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("exo-model: error: --urdf ") and "expected a writable file path" in err[0]
