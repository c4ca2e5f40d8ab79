"""The shipped policies: small, loadable, exportable to ONNX with torch's outputs, evaluated by ``--pretrained``."""

import json

import numpy as np
import pytest
import torch

from monopick.cli import main as cli
from monopick.onnx_export import export_onnx, load_actor
from monopick.policy import PRETRAINED, load_actor_critic, pretrained_paths


def test_shipped_policies_are_small_and_load():
    paths = pretrained_paths()
    assert [p.name for p in paths] == list(PRETRAINED)
    modes = []
    for path in paths:
        assert path.stat().st_size < 10 * 2**20, path
        model, cfg, _ = load_actor_critic(path)
        modes.append(cfg.obs_mode)
        assert all(torch.isfinite(v).all() for v in model.state_dict().values() if v.is_floating_point())
    assert modes == ["state", "pixels", "state", "pixels", "pixels", "pixels"]


def test_shipped_pixel_policy_exports_to_onnx_with_torchs_actions(tmp_path, rng):
    ort = pytest.importorskip("onnxruntime")
    path = pretrained_paths()[1]
    onnx_path = export_onnx(path, tmp_path / "pixels.onnx")
    graph, examples = load_actor(path)
    batch = int(rng.integers(1, 6))
    inputs = {
        "rgb": torch.from_numpy(rng.integers(0, 256, (batch, *examples["rgb"].shape[1:]), dtype=np.uint8)),
        "cpe": torch.from_numpy((rng.normal(size=(batch, 3)) * 0.1 + (0.0, 0.8, 0.2)).astype(np.float32)),
    }
    with torch.no_grad():
        want = graph(*inputs.values()).numpy()
    got = ort.InferenceSession(str(onnx_path)).run(None, {k: v.numpy() for k, v in inputs.items()})[0]
    np.testing.assert_allclose(got, want, atol=1e-5)


def test_eval_pretrained_tables_the_expert_and_every_shipped_policy(tmp_path):
    argv = ["eval", "--pretrained", "--episodes", "2", "--num-envs", "2", "--device", "cpu", "--quiet"]
    assert cli([*argv, "--record-failures", "0", "--out", str(tmp_path)]) == 0
    rows = json.loads((tmp_path / "table.json").read_text())["rows"]
    assert [r["policy"].split("/")[-1] for r in rows] == ["expert", *PRETRAINED]
    assert all(r["episodes"] == 2 for r in rows)


def test_an_evaluation_chooses_the_appearance_not_the_policys_training_run():
    from monopick.policy import PRETRAINED_DIR, trained_env_settings
    from monopick.training.checkpoints import POLICY_FORMAT, load_checkpoint

    path = PRETRAINED_DIR / "paper-pixels-camera.pt"
    saved = load_checkpoint(path, kind=POLICY_FORMAT)["env_config"]
    assert (saved["appearance"], saved["appearance_strength"], saved["appearance_share"]) == ("train_camera", 1.0, 0.5)
    assert not [k for k in trained_env_settings(str(path)) if k.startswith("appearance")]
