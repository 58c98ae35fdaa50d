"""The VAE's training entry point (`python -m flowmaps.train_vae`)."""

from flowmaps import train_vae


def test_missing_data_is_one_line(tmp_path, capsys):
    assert train_vae.main(["--habit", "2", "--data", str(tmp_path / "none"), "--out", str(tmp_path)]) == 2
    assert "python -m sim.dataset --habit 2" in capsys.readouterr().err
