"""Weights files that are not checkpoints get the project's own error, naming the file."""

import argparse

import pytest
import torch

from navol.errors import CheckpointError
from navol.policy.weights import read_weights_file


@pytest.mark.parametrize("content,expect", [
    (b"hello, not weights\n", "not a PyTorch checkpoint"),
    (bytes(range(1, 256)) * 4, "not a PyTorch checkpoint"),
    (b"PK\x03\x04broken zip", "cannot read the PyTorch checkpoint"),
])
def test_non_checkpoint_files_get_the_projects_error(tmp_path, content, expect):
    p = tmp_path / "navdp-cross-modal.ckpt"
    p.write_bytes(content)
    with pytest.raises(CheckpointError, match=expect) as e:
        read_weights_file(p)
    assert str(p) in str(e.value) and "weights_only=False" not in str(e.value) and "file an issue" not in str(e.value)


def test_a_torch_file_with_objects_is_refused_without_pytorchs_advice(tmp_path):
    p = tmp_path / "obj.ckpt"
    torch.save({"w": torch.zeros(2), "args": argparse.Namespace(lr=1)}, p)
    with pytest.raises(CheckpointError, match="runs no code") as e:
        read_weights_file(p)
    assert "weights_only=False" not in str(e.value)
    torch.save({"w": torch.zeros(2)}, p)
    assert torch.equal(read_weights_file(p)["w"], torch.zeros(2))
