"""The exported ONNX actor computes what the torch actor computes."""

import numpy as np
import pytest
import torch

from monopick.onnx_export import export_onnx, load_actor
from monopick.train import train

ort = pytest.importorskip("onnxruntime")


@pytest.mark.parametrize("mode", ["pixels", "state"])
def test_onnx_actions_equal_torch(tmp_path, rng, mode):
    argv = ["--preset", "cpu-smoke", "--quiet", "--num-envs", "2", "--image-size", "32", "--iterations", "1"]
    run = train([*argv, "--ppo-obs-mode", mode, "--out", str(tmp_path / "run")])
    path = export_onnx(run / "policy.pt", tmp_path / "policy.onnx")
    graph, examples = load_actor(run / "policy.pt")
    session = ort.InferenceSession(str(path))
    assert [i.name for i in session.get_inputs()] == list(examples)
    batch = int(rng.integers(1, 9))  # the batch dimension is dynamic
    inputs = {
        "rgb": torch.from_numpy(rng.integers(0, 256, (batch, 3, 32, 32), dtype=np.uint8)),
        "cpe": torch.from_numpy(rng.normal(size=(batch, 3)).astype(np.float32)),
        "state": torch.from_numpy(rng.normal(size=(batch, examples.get("state", torch.zeros(1, 23)).shape[1]))
                                  .astype(np.float32) * 0.3),
    }  # fmt: skip
    inputs = {k: inputs[k] for k in examples}
    with torch.no_grad():
        want = graph(*inputs.values()).numpy()
    got = session.run(None, {k: v.numpy() for k, v in inputs.items()})[0]
    assert got.shape == (batch, 7)
    np.testing.assert_allclose(got, want, atol=1e-5)
    assert np.abs(want).max() > 1e-3  # a real output, not all zeros
