"""Building a method by name (eval/methods/__init__.py)."""

import pytest

from eval.methods import build_method


def test_unknown_method_a_protocol_it_cannot_answer_and_a_missing_checkpoint(data_root, tmp_path):
    with pytest.raises(ValueError, match="'tap_lgx' cannot run the distributional protocol: it answers explores"):
        build_method("tap_lgx", 1, data_root, [data_root], protocol="distributional")
    with pytest.raises(ValueError, match="unknown method 'flowmap'"):
        build_method("flowmap", 1, data_root, tmp_path)
    with pytest.raises(FileNotFoundError, match="python -m flowmaps.train_vae --habit 1"):
        build_method("flowmaps", 1, data_root, tmp_path)
