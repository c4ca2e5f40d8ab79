"""Which image encoder a warp-augmented fit makes indifferent to how the camera looks: each network of
:data:`monopick.rl.networks.PRESETS` is fitted, from scratch and with the same seed, to imitate the scripted expert
on the same expert rollouts, every image warped on its own as DAgger's update warps it (``--shift``,
``--rotate-deg``, ``--zoom``), then scored on rollouts of a draw it never saw: as rendered, under the same warps, and
under held-out rendered perturbations (``--perturb``, which the fit never saw). Open loop (the expert drives every
env, so each network is scored on the same states): what a closed loop does with the error is
``benchmarks.held_warp``'s and ``monopick eval --perturb``'s. A network whose error under a perturbation stays near
its as-rendered error has learnt where the cube lies relative to what moves with it (the visible finger), not
where it lies on the image. With ``--margin M`` the fit's rollouts are rendered with M pixels beyond each edge
(``EnvConfig.image_margin``), so that its warps cut true views out of them (the tests are rendered without).

    python -m benchmarks.encoder_invariance --networks fast keypoints --shift 2 --rotate-deg 2 --zoom 0.1 \
        --perturb zoom mount_angle --device cpu --seed 5

Rows: network, condition, ``pos_rms`` (the position part of the action, 3 numbers), ``near_pos_rms`` (the same over
the steps within 5 cm of the white cube before the grasp) and ``near_xyz_rms`` (its x, y, z apart),
``gripper_agree``, ``ratio`` and ``near_ratio`` (each over the network's own as-rendered one).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import torch
from tqdm import tqdm

from benchmarks.common import report
from benchmarks.imitation_error import PHASES, expert_rollout
from monopick import EnvConfig, PickPlaceEnv
from monopick.render.perturbations import HELD_OUT, TRAINING_LOOKS
from monopick.rl.augment import Augmentation, augment_images
from monopick.rl.config import ModelConfig
from monopick.rl.networks import PRESETS, ActorCritic

Dataset = dict[str, torch.Tensor]


def collect(
    look: str, num_envs: int, steps: int, seed: int, device: str | None, image_size: int, margin: int = 0
) -> Dataset:
    """The expert's rollouts under ``look`` (``"none"``: as rendered): ``rgb`` uint8 (S, 3, H, W) (H = W =
    ``image_size + 2 * margin``), ``cpe`` (S, 3) [m], ``action`` (S, 7) and ``phase`` int64 (S,) (index into
    :data:`benchmarks.imitation_error.PHASES`), with S = num_envs x steps."""
    cfg = EnvConfig(
        num_envs=num_envs, device=device, seed=seed, image_size=image_size, image_margin=margin, appearance=look
    )
    env = PickPlaceEnv(cfg)
    parts: dict[str, list[torch.Tensor]] = {"rgb": [], "cpe": [], "action": [], "phase": []}
    for _, obs, target, phase in expert_rollout(env, steps):
        parts["rgb"].append(obs["rgb"].clone())
        parts["cpe"].append(obs["cpe"].clone())
        parts["action"].append(target.clone())
        parts["phase"].append(phase.clone())
    return {key: torch.cat(chunks) for key, chunks in parts.items()}


def fit(
    network: str,
    data: Dataset,
    warps: Augmentation,
    fit_steps: int,
    batch: int,
    lr: float,
    seed: int,
    image_size: int | None = None,
) -> ActorCritic:
    """A pixel actor of preset ``network`` on ``image_size`` images (None: ``data``'s side) fitted by Adam to
    ``data``'s actions (each dimension's error weighted by the inverse of its variance floored at 1e-4, close to
    DAgger's 1 / (variance + teacher_variance_eps)), every minibatch image warped by ``warps`` (cut from the margin
    ``data`` may have)."""
    image_size = image_size or data["rgb"].shape[-1]
    model = ActorCritic(ModelConfig(network=network), action_dim=7, image_size=image_size, seed=seed)
    model.to(data["rgb"].device)
    model.update_normalizers({"cpe": data["cpe"]})
    weights = 1.0 / data["action"].var(0).clamp_min(1e-4)
    optimizer = torch.optim.Adam(model.actor_parameters(), lr=lr)
    generator = torch.Generator(device=data["rgb"].device).manual_seed(seed)
    for _ in tqdm(range(fit_steps), desc=f"fit {network}", unit="step", leave=False):
        index = torch.randint(data["rgb"].shape[0], (batch,), generator=generator, device=data["rgb"].device)
        obs = {"rgb": augment_images(data["rgb"][index], warps, generator, image_size), "cpe": data["cpe"][index]}
        error = model.actor_mean(model.normalize_obs(obs)) - data["action"][index]
        loss = (error.square() * weights).mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
    return model.eval()


@torch.no_grad()
def score(model: ActorCritic, data: Dataset, warps: Augmentation, seed: int, batch: int = 1024) -> dict[str, float]:
    """``pos_rms`` and ``gripper_agree`` of ``model``'s mean action against ``data``'s, each image warped by
    ``warps`` (all strengths 0: as they are); ``near_pos_rms`` over the steps of the ``near`` phase alone (within
    5 cm of the white cube, not grasped: where a drift becomes a missed grasp), ``near_xyz_rms`` its three axes
    (the action's x, y, z) apart."""
    generator = torch.Generator(device=data["rgb"].device).manual_seed(seed)
    squared, agree = [], []
    for start in range(0, data["rgb"].shape[0], batch):
        rgb = augment_images(data["rgb"][start : start + batch], warps, generator)
        own = model.actor_mean(model.normalize_obs({"rgb": rgb, "cpe": data["cpe"][start : start + batch]}))
        target = data["action"][start : start + batch]
        squared.append((own[:, :3] - target[:, :3]).double().square())
        agree.append(((own[:, 6] >= 0) == (target[:, 6] >= 0)).double())
    per_axis, agreement = torch.cat(squared), torch.cat(agree)
    error = per_axis.mean(1)
    near = data["phase"] == PHASES.index("near")
    return {
        "pos_rms": round(float(error.mean().sqrt()), 4),
        "near_pos_rms": round(float(error[near].mean().sqrt()), 4) if near.any() else None,
        "near_xyz_rms": [round(float(v), 4) for v in per_axis[near].mean(0).sqrt()] if near.any() else None,
        "gripper_agree": round(float(agreement.mean()), 3),
    }


def measure(
    networks: Sequence[str],
    warps: Augmentation,
    perturbs: Sequence[str],
    num_envs: int,
    steps: int,
    fit_steps: int,
    device: str | None = None,
    seed: int = 0,
    image_size: int = 64,
    batch: int = 256,
    lr: float = 3e-4,
    train_look: str = "none",
    margin: int = 0,
) -> list[dict]:
    """One row per (network, condition): as rendered, ``warped`` (the fit's own warps) and each of ``perturbs``,
    on rollouts of the draw ``seed + 1`` (the fit's are ``seed``'s, rendered under ``train_look`` with ``margin``
    pixels beyond each edge)."""
    train = collect(train_look, num_envs, steps, seed, device, image_size, margin)
    tests = {look: collect(look, num_envs, steps, seed + 1, device, image_size) for look in ("none", *perturbs)}
    plain = Augmentation()
    rows = []
    for network in networks:
        model = fit(network, train, warps, fit_steps, batch, lr, seed, image_size)
        conditions = [("none", tests["none"], plain), ("warped", tests["none"], warps)]
        conditions += [(look, tests[look], plain) for look in perturbs]
        base = None
        for name, data, condition_warps in conditions:
            row = {"benchmark": "encoder_invariance", "network": network, "train_look": train_look, "margin": margin}
            row["condition"] = name
            row |= score(model, data, condition_warps, seed)
            base = base or row
            row["ratio"] = round(row["pos_rms"] / base["pos_rms"], 2)
            near = row["near_pos_rms"] is not None and base["near_pos_rms"]
            row["near_ratio"] = round(row["near_pos_rms"] / base["near_pos_rms"], 2) if near else None
            rows.append(row)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--networks", nargs="+", choices=sorted(PRESETS), default=["fast", "keypoints"])
    parser.add_argument("--shift", type=float, default=2.0, help="the fit's largest shift per axis, pixels")
    parser.add_argument("--rotate-deg", type=float, default=2.0, help="the fit's largest turn, degrees")
    parser.add_argument("--zoom", type=float, default=0.1, help="the fit's zoom in [1 - zoom, 1 + zoom]")
    parser.add_argument("--perturb", nargs="*", choices=HELD_OUT, default=["zoom", "mount_angle"])
    parser.add_argument(
        "--train-look", choices=("none", *TRAINING_LOOKS), default="none", help="how the fit's rollouts are rendered"
    )
    parser.add_argument(
        "--margin", type=int, default=0, help="pixels rendered beyond each edge of the fit's images (RAD's crops)"
    )
    parser.add_argument("--num-envs", type=int, default=32)
    parser.add_argument("--steps", type=int, default=200, help="expert steps per env, for the fit and each test")
    parser.add_argument("--fit-steps", type=int, default=2000, help="Adam steps of each network's fit")
    parser.add_argument("--device", default=None)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.shift < 0 or args.rotate_deg < 0 or not 0 <= args.zoom < 1 or args.margin < 0:
        parser.error("--shift, --rotate-deg and --margin must be >= 0 and --zoom in [0, 1)")
    warps = Augmentation(shift=args.shift, rotate_deg=args.rotate_deg, zoom=args.zoom)
    rows = measure(
        args.networks,
        warps,
        args.perturb,
        args.num_envs,
        args.steps,
        args.fit_steps,
        args.device,
        args.seed,
        train_look=args.train_look,
        margin=args.margin,
    )
    columns = (
        "network",
        "condition",
        "pos_rms",
        "near_pos_rms",
        "near_xyz_rms",
        "gripper_agree",
        "ratio",
        "near_ratio",
    )
    report(rows, columns)


if __name__ == "__main__":
    main()
