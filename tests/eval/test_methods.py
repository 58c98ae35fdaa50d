"""Building a method by name (eval/methods/__init__.py)."""

import pytest

from eval.methods import DISTRIBUTIONAL_METHODS, build_method


def test_unknown_method_and_missing_checkpoint(data_root, tmp_path):
    with pytest.raises(ValueError, match="unknown method 'homer'"):
        build_method("homer", 1, data_root, tmp_path, choices=DISTRIBUTIONAL_METHODS)
    with pytest.raises(ValueError, match="unknown method 'flowmap'"):
        build_method("flowmap", 1, data_root, tmp_path)
    with pytest.raises(FileNotFoundError, match="python -m flowmaps.train_vae --habit 1"):
        build_method("flowmaps", 1, data_root, tmp_path)
