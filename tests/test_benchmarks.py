"""The benchmark suite runs end to end at small sizes on the CPU and reports valid JSON, tables and a plot."""

import json

from benchmarks.__main__ import BENCHMARKS, main


def test_whole_suite_at_small_sizes(tmp_path):
    assert main(["--quick", "--device", "cpu", "--num-envs", "1", "2", "--out", str(tmp_path)]) == 0
    report = json.loads((tmp_path / "results.json").read_text())
    assert report["meta"]["versions"]["warp-lang"] and report["meta"]["cards"]
    seen = {row["benchmark"] for row in report["results"]}
    assert seen == set(BENCHMARKS)
    for row in report["results"]:
        rate = row.get("env_steps_per_s") or row.get("ours_images_per_s")
        assert rate and rate > 0, row
        assert row["command"].startswith("python ")
    assert "## env_step" in (tmp_path / "results.md").read_text()
    assert (tmp_path / "throughput.png").stat().st_size > 10_000


def test_imitation_error_is_zero_for_the_expert_itself_and_not_for_a_zero_policy():
    import argparse

    from benchmarks.imitation_error import PHASES, measure

    args = argparse.Namespace(
        num_envs=2, device="cpu", seed=3, steps=40, image_size=8, perturb=None, perturb_strength=None
    )
    expert = {row["phase"]: row for row in measure("expert", args)}
    zero = {row["phase"]: row for row in measure("zero", args)}
    assert set(expert) == set(PHASES) and abs(sum(row["share"] for row in expert.values()) - 1.0) < 1e-2
    reached = [p for p in PHASES if expert[p]["share"] > 0]
    assert "far" in reached and "near" in reached  # 40 expert steps reach the cube
    for phase in reached:
        assert expert[phase]["pos_rms"] == 0.0 and expert[phase]["rot_rms"] == 0.0
        assert expert[phase]["gripper_agree"] == 1.0
    assert zero["far"]["pos_rms"] > 0.05  # the expert moves at speed while far from the cube
    closing = [p for p in reached if expert[p]["closed_grip_p95"] is not None]
    assert closing and all(expert[p]["closed_grip_p95"] == -1.0 for p in closing)  # 40 steps close the hand
    assert all(zero[p]["closed_grip_p95"] == 0.0 for p in closing)


def test_imitation_error_scores_the_student_on_the_perturbed_images(rng):
    import argparse

    from benchmarks.imitation_error import measure

    seed = int(rng.integers(99))

    def far_phase(perturb: str | None, strength: float | None) -> dict:
        args = argparse.Namespace(num_envs=2, device="cpu", seed=seed, steps=6, image_size=None, perturb=perturb,
                                  perturb_strength=strength)  # fmt: skip
        return measure("monopick/pretrained/paper-pixels.pt", args)[0]

    plain, zero, full = far_phase(None, None), far_phase("mount", 0.0), far_phase("mount", None)
    assert (plain["perturb"], zero["perturb"], full["perturb"]) == ("none", "mount x0.0", "mount")
    assert abs(zero["pos_rms"] - plain["pos_rms"]) < 1e-3  # strength 0 renders the plain scene (within a grey level)
    assert abs(full["pos_rms"] - plain["pos_rms"]) > 1e-3  # the student saw the moved camera


def test_network_benchmark_times_every_preset_and_counts_parameters():
    from benchmarks.networks import main as networks
    from monopick.rl.networks import PRESETS

    assert {"paper", "fast", "keypoints", "relkeypoints"} <= set(PRESETS)
    rows = networks(["--batch-size", "4", "--image-size", "32", "--steps", "1", "--channels-last"])
    assert [r["network"] for r in rows] == [*PRESETS, "paper", "fast", "state"]
    assert all(r["samples_per_s"] > 0 and r["params"] > 1000 for r in rows)
    assert rows[0]["params"] > rows[1]["params"]  # the paper's network is the big one


def test_augment_benchmark_times_this_version_beside_another_versions_file(tmp_path):
    from pathlib import Path

    import monopick.rl.augment
    from benchmarks.augment import main as augment

    copy = tmp_path / "augment_copy.py"
    copy.write_text(Path(monopick.rl.augment.__file__).read_text())
    rows = augment(["--batch-size", "4", "--image-size", "16", "--steps", "1", "--baseline", str(copy)])
    assert [r["version"].split()[0] for r in rows] == ["this", "baseline"]
    assert all(r["images_per_s"] > 0 and r["batch"] == [4, 6, 16, 16] for r in rows)


def test_saliency_is_the_actions_derivative_by_finite_differences(rng):
    import torch

    from benchmarks.saliency import action_saliency
    from monopick.rl.config import ModelConfig
    from monopick.rl.networks import ActorCritic

    torch.manual_seed(int(rng.integers(2**31)))
    model = ActorCritic(ModelConfig(network="fast"), 7, image_size=32, state_dim=4, seed=int(rng.integers(999)))
    obs = {"rgb": torch.randint(0, 256, (2, 3, 32, 32), dtype=torch.uint8), "cpe": torch.randn(2, 3)}
    action = int(rng.integers(7))
    saliency = action_saliency(model, obs, action)
    assert saliency.shape == (2, 32, 32) and saliency.gt(0).any()
    rgb = obs["rgb"].float()
    for _ in range(4):
        b, y, x = int(rng.integers(2)), int(rng.integers(32)), int(rng.integers(32))
        total = 0.0
        for c in range(3):  # central differences of one grey level, per channel; the saliency sums their sizes
            up, down = rgb.clone(), rgb.clone()
            up[b, c, y, x] += 0.5
            down[b, c, y, x] -= 0.5
            with torch.no_grad():
                mu = [model.actor_mean(model.normalize_obs({**obs, "rgb": image}))[b, action] for image in (up, down)]
            total += abs(float(mu[0] - mu[1]))
        assert abs(float(saliency[b, y, x]) - total) <= 0.02 * total + 1e-6, (b, y, x)


def test_saliency_cli_writes_the_tiles_of_the_asked_phase(tmp_path):
    from PIL import Image

    from benchmarks.saliency import main as saliency

    out = tmp_path / "s.png"
    args = ["--policy", "monopick/pretrained/paper-pixels.pt", "--phase", "far", "--num-envs", "2", "--steps", "2"]
    result = saliency([*args, "--every", "1", "--tiles", "3", "--scale", "2", "--out", str(out)])
    assert result["frames"] == 4 and 0.0 < result["top_share_median"] <= 1.0  # 2 envs far from the cube, 2 steps
    assert Image.open(out).size == (2 * 128, 3 * 2 * 64)  # image beside saliency, 3 tiles, scale 2


def test_hand_off_takes_exactly_the_handed_part_from_the_expert(rng):
    import torch

    from benchmarks.hand_off import PARTS, handed_off

    own, expert = (torch.as_tensor(rng.uniform(-1, 1, (5, 7)), dtype=torch.float32) for _ in range(2))
    kept = own.clone()
    for part, columns in PARTS.items():
        action = handed_off(lambda obs: own, lambda obs: expert, part)({})
        taken = torch.zeros(7, dtype=torch.bool)
        taken[columns] = True
        assert torch.equal(action[:, taken], expert[:, taken]) and torch.equal(action[:, ~taken], own[:, ~taken])
    assert torch.equal(own, kept)  # the student's own tensor is not written


def test_hand_off_of_every_number_is_the_expert_and_of_none_the_student():
    from benchmarks.hand_off import measure

    seed = 5
    zero = {row["expert_sets"]: row for row in measure("zero", ["none", "all"], 2, "cpu", seed, renderer="none")}
    (expert,) = measure("expert", ["none"], 2, "cpu", seed, renderer="none")
    assert zero["none"]["grasp"] == 0 and zero["none"]["failures"] == "never_grasped 2"
    assert expert["stack"] == 2
    keys = ("grasp", "lift_align", "stack", "mean_steps", "mean_reward")
    assert {k: zero["all"][k] for k in keys} == {k: expert[k] for k in keys}


def test_hand_off_plot_draws_every_row_and_tolerates_a_missing_one(tmp_path):
    from PIL import Image

    from benchmarks.hand_off import plot_rows

    def row(policy, look, part, stack):
        return {"policy": policy, "perturb": look, "expert_sets": part, "grasp": stack + 3, "stack": stack,
                "episodes": 9}  # fmt: skip

    rows = [row("a/p.pt", "mount", "none", 1), row("a/p.pt", "mount", "arm", 7), row("b/q.pt", "zoom", "none", 2)]
    path = plot_rows(rows, tmp_path / "bars.png")
    width, height = Image.open(path).size
    assert width >= 600 and height > 300


def test_held_warp_hands_the_policy_each_episodes_held_warp_and_draws_anew_only_where_one_began(rng):
    import torch

    from benchmarks.held_warp import warped
    from monopick.rl.augment import Augmentation, EpisodeWarp

    n = 6
    seen = []
    warp = EpisodeWarp(
        n, Augmentation(shift=2.0, rotate_deg=3.0, zoom=0.1), seed=int(rng.integers(1 << 30)), device="cpu"
    )
    act, on_step = warped(lambda obs: seen.append(obs["rgb"]) or torch.zeros(n, 7), warp)

    def frame():
        return {"rgb": torch.randint(0, 256, (n, 3, 16, 16), dtype=torch.uint8), "cpe": torch.zeros(n, 3)}

    first = frame()
    act(first)
    warps_then = warp.warps.clone()
    assert torch.equal(seen[-1], warp.observe(first, torch.zeros(n, dtype=torch.bool))["rgb"])
    assert not torch.equal(seen[-1], first["rgb"])  # every env drew a warp at the reset
    ended = torch.tensor([True, False, False, True, False, False])
    on_step({}, torch.arange(n), ended, {})
    act(frame())
    assert torch.equal(warp.warps[~ended], warps_then[~ended])  # held through the episode
    assert not torch.isclose(warp.warps[ended], warps_then[ended]).all(dim=(1, 2)).any()  # the new ones drew anew
    on_step({}, torch.arange(n), torch.zeros(n, dtype=torch.bool), {})
    kept = warp.warps.clone()
    act(frame())
    assert torch.equal(warp.warps, kept)


def test_encoder_invariance_fits_each_network_to_the_expert_and_scores_it_per_condition(rng):
    import torch

    from benchmarks.encoder_invariance import collect, fit, measure, score
    from monopick.rl.augment import Augmentation

    seed = int(rng.integers(1000))
    data = collect("none", 2, 40, seed, "cpu", 32)
    assert data["rgb"].dtype == torch.uint8 and data["rgb"].shape == (80, 3, 32, 32)
    assert data["cpe"].shape == (80, 3) and data["action"].shape == (80, 7) and data["phase"].shape == (80,)
    plain = Augmentation()
    untrained = fit("keypoints", data, plain, 0, 16, 1e-3, seed)
    fitted = fit("keypoints", data, Augmentation(shift=1.0), 150, 16, 1e-3, seed)
    scored = score(fitted, data, plain, seed)
    assert scored["pos_rms"] < 0.7 * score(untrained, data, plain, seed)["pos_rms"]
    xyz = torch.tensor(scored["near_xyz_rms"])  # 40 expert steps reach the cube: the near phase has steps
    assert abs(float(xyz.square().mean().sqrt()) - scored["near_pos_rms"]) < 1e-3

    rows = measure(["fast"], plain, ["zoom"], 2, 8, 2, device="cpu", seed=seed, image_size=32, batch=8)
    assert [(row["network"], row["condition"]) for row in rows] == [("fast", c) for c in ("none", "warped", "zoom")]
    none, warped, _ = rows
    assert none["ratio"] == 1.0 and warped["pos_rms"] == none["pos_rms"]  # warps of strength 0 change nothing
    assert warped["near_pos_rms"] == none["near_pos_rms"] and none["near_ratio"] in (1.0, None)
    assert all(0.0 <= row["gripper_agree"] <= 1.0 and row["pos_rms"] > 0 for row in rows)
