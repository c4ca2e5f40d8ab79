"""``monopick soup``: the weighted mean of several policies' networks (against float64 numpy), and its refusals."""

import hashlib

import numpy as np
import pytest
import torch

from monopick.cli import main as cli
from monopick.policy import PRETRAINED_DIR, load_actor_critic
from monopick.training.checkpoints import POLICY_FORMAT, load_checkpoint, widen_state_inputs
from monopick.training.soup import average_policies, soup_weights, write_soup

PIXELS = [PRETRAINED_DIR / name for name in ("paper-pixels.pt", "paper-pixels-robust.pt", "paper-pixels-camera.pt")]


def digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_the_soup_is_the_weighted_mean_of_every_tensor(tmp_path, rng):
    raw = rng.uniform(0.0, 1.0, size=3)
    raw[rng.integers(3)] = 0.0  # a zero weight leaves its file out
    out = tmp_path / "soup.pt"
    out.write_bytes(b"not a policy")  # poisoned: the soup must replace it whole
    before = [digest(p) for p in PIXELS]
    write_soup(out, PIXELS, raw.tolist())
    assert [digest(p) for p in PIXELS] == before  # the ingredients are read, never written
    soup = load_checkpoint(out, kind=POLICY_FORMAT)
    width = soup["model"]["critic_trunk.0.weight"].shape[1]  # the widest file's; older critics read fewer entries
    parts = [widen_state_inputs(load_checkpoint(p, kind=POLICY_FORMAT)["model"], width) for p in PIXELS]
    mix = raw / raw.sum()
    assert [entry["weight"] for entry in soup["init_policy"]["soup"]] == pytest.approx(mix.tolist())
    assert set(soup["model"]) == set(parts[0])
    for name, tensor in soup["model"].items():
        want = sum(w * part[name].double().numpy() for w, part in zip(mix, parts, strict=True))
        assert tensor.dtype == parts[0][name].dtype, name
        np.testing.assert_allclose(tensor.double().numpy(), want, rtol=1e-6, atol=1e-7, err_msg=name)
    model, cfg, size = load_actor_critic(out)  # an ordinary policy file
    assert (cfg.obs_mode, size) == ("pixels", 64)


def test_a_soup_of_one_file_acts_as_that_file(tmp_path, rng):
    chosen = int(rng.integers(len(PIXELS)))
    weights = [0.0] * len(PIXELS)
    weights[chosen] = float(rng.uniform(0.1, 5.0))
    write_soup(tmp_path / "one.pt", PIXELS, weights)
    soup, _, _ = load_actor_critic(tmp_path / "one.pt")
    alone, cfg, size = load_actor_critic(PIXELS[chosen])
    batch = int(rng.integers(1, 5))
    obs = {
        "rgb": torch.from_numpy(rng.integers(0, 256, (batch, 3 * cfg.frame_stack, size, size), dtype=np.uint8)),
        "cpe": torch.from_numpy((rng.normal(size=(batch, 3)) * 0.1 + (0.0, 0.8, 0.2)).astype(np.float32)),
    }
    with torch.no_grad():
        torch.testing.assert_close(
            soup.actor_mean(soup.normalize_obs(obs)), alone.actor_mean(alone.normalize_obs(obs)), rtol=0, atol=0
        )


def test_soup_weights_are_normalised_and_bad_ones_refused(rng):
    raw = rng.uniform(0.01, 3.0, size=4).tolist()
    assert sum(soup_weights(4, raw)) == pytest.approx(1.0)
    assert soup_weights(3, None) == [1 / 3] * 3
    for bad, words in (([1.0, 2.0], "2 weights given for 4"), ([0.0] * 4, "all 0"), ([1, -1, 1, 1], ">= 0"),
                       ([1, float("nan"), 1, 1], ">= 0")):  # fmt: skip
        with pytest.raises(ValueError, match=words):
            soup_weights(4, bad)


def test_networks_that_differ_are_refused_naming_what_differs():
    with pytest.raises(ValueError, match="obs_mode='state'.*'pixels'"):
        average_policies([PIXELS[0], PRETRAINED_DIR / "paper-state.pt"])


def test_the_cli_writes_a_soup_and_refuses_to_overwrite_an_ingredient(tmp_path, capsys):
    target = tmp_path / "copy.pt"
    target.write_bytes(PIXELS[0].read_bytes())
    before = digest(target)
    assert cli(["soup", str(target), str(PIXELS[1]), "--out", str(target)]) == 2
    assert "one of the policies being mixed" in capsys.readouterr().err
    assert digest(target) == before
    out = tmp_path / "sub" / "soup.pt"
    assert cli(["soup", str(PIXELS[0]), str(PIXELS[1]), "--weights", "1", "3", "--out", str(out)]) == 0
    assert [e["weight"] for e in load_checkpoint(out, kind=POLICY_FORMAT)["init_policy"]["soup"]] == [0.25, 0.75]
    assert f"0.25 x {PIXELS[0]} + 0.75 x {PIXELS[1]}" in capsys.readouterr().out
    assert cli(["soup", str(tmp_path / "missing.pt"), "--out", str(tmp_path / "x.pt")]) == 2
    assert "no checkpoint at" in capsys.readouterr().err
