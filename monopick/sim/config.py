"""Configuration of the pick-and-stack environment, and the names of its choices.

A leaf: it imports the standard library and two plain-data modules only (no warp, torch or newton), so a command
line, a run file or a test can build and check an :class:`EnvConfig` without loading the simulator. Warp is loaded
only where a device has to be resolved."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field, fields
from typing import Any

from ..render.perturbations import PERTURBATIONS, parse_aspects
from .scene_spec import SceneSpec

MAX_IMAGE_SIZE = 1024
RENDERERS = ("warp", "newton", "none")
"""Camera back ends by ``EnvConfig.renderer`` (:func:`monopick.render.camera.make_camera`); ``"none"`` builds no
camera (state policies read no image)."""
PHYSICS_BACKENDS = ("mujoco-warp", "mujoco-c")
"""Physics back ends by ``EnvConfig.physics_backend`` (:func:`monopick.sim.physics.make_physics`)."""
REWARD_KINDS = ("paper", "staged")
GRIPPER_KINDS = ("binary", "position")
"""Rewards by ``EnvConfig.reward``; ``RewardParams.kind`` is the index here: 0 Algorithm 3
(:mod:`monopick.kernels.reward`), 1 the staged reward (:func:`monopick.kernels.reward.staged_reward`)."""


def resolve_device(device: str | None) -> str:
    """``device``, or where there is none named, the first GPU if there is one, else the CPU."""
    if device is None:
        import warp as wp  # here, not at the top: importing the config loads no simulator

        return "cuda:0" if wp.get_cuda_device_count() > 0 else "cpu"
    return device


@dataclass
class EnvConfig:
    """Everything that defines a :class:`monopick.PickPlaceEnv`. Lengths in m, angles in rad, times in s."""

    num_envs: int = 16
    """Number of parallel sub-environments (Newton worlds)."""
    device: str | None = None
    """Warp/torch device: ``"cpu"``, ``"cuda"`` or ``"cuda:K"``; ``None`` picks the first GPU if there is one."""
    seed: int = 0
    """Seed of every random draw (resets, joint noise)."""
    image_size: int = 64
    """Side of the square eye-in-hand image [px]."""
    image_margin: int = 0
    """Pixels rendered beyond each edge of the image at the same focal length (a wider field of view on a larger
    image, so ``obs["rgb"]`` is (N, 3, S, S) with S = ``image_size + 2 * image_margin``), for training: the
    learner's shifts, turns and zooms cut true pinhole views out of it (RAD's crops) where a warp of the bare image
    could only repeat its edge's pixels; a network reads the centre ``image_size`` square, which is the image as
    rendered without a margin. Not kept when a trained policy is evaluated."""
    renderer: str = "warp"
    """Camera back end: ``"warp"`` (ours), ``"newton"`` (Newton's SensorCamera, the reference) or ``"none"``: no
    camera at all, for state policies (``obs`` then has no ``"rgb"``; a step skips the render)."""
    appearance: str = "none"
    """Visual randomisation (``"train"``) or a held-out perturbation of the image, drawn per world at every episode
    start (:data:`monopick.render.perturbations.PERTURBATIONS`); ``"none"``: the benchmark scene. Needs
    ``renderer="warp"``."""
    appearance_strength: float = 1.0
    """Share (0..1) of each drawn aspect's departure from the benchmark scene (1: ``appearance``'s ranges; a widening
    schedule, ``DaggerConfig.teacher_widen_at``, sets it as it goes)."""
    appearance_scaled: str = "all"
    """The aspects ``appearance_strength`` (and so a widening schedule) scales: ``"all"`` or comma-separated names of
    :data:`monopick.render.perturbations.ASPECTS` (``light``, ``tint``, ``noise``, ``camera``); the others are drawn
    from ``appearance``'s whole ranges at any strength (``"light"``: a student that already copes with the camera's
    offsets keeps seeing them while the light widens)."""
    appearance_share: float = 1.0
    """Chance (0..1] that a world's episode draws from ``appearance``; the other episodes render the benchmark scene
    (plain worlds beside randomised ones, so that a fine-tune keeps fitting the scene it already solves)."""
    fov_deg: float = 75.0
    """Horizontal field of view of the camera [deg]."""
    depth: bool = False
    """Also return ``obs["depth"]`` (N, H, W) float32 [m along the view axis, 0 where nothing is hit]; ``"warp"``
    renderer only. For inspection: the paper's policy never sees depth, and the networks do not read it."""
    shadows: bool = False
    """Hard shadows in the ``"warp"`` renderer."""
    validate_actions: bool = True
    """Raise on NaN / inf actions (on the CPU before simulating them, on a GPU a few steps later, without a host
    sync: :mod:`monopick.sim.action_check`). Either way non-finite entries act as 0 (the arm holds still) and are
    counted in ``info["nonfinite_actions"]``."""
    episode_length: int = 300
    """Time limit in policy steps (derived from ``episode_seconds`` when ``policy_rate`` is set)."""
    autoreset: bool = True
    """Reset a world inside ``step`` when its episode ends (the returned observation is then the next episode's
    first); with False the caller resets finished worlds with ``reset(mask=...)``."""
    policy_dt: float = 1.0 / 60.0
    """Duration of one policy step (``1 / policy_rate`` when that is set)."""
    physics_substeps: int = 2
    """Physics steps per policy step (``physics_rate / policy_rate`` when that is set)."""
    policy_rate: float | None = None
    """Policy steps per second [Hz]. When set, the rate changes nothing but how often the policy acts: it derives
    ``policy_dt``, ``physics_substeps`` (physics stays at ``physics_rate``), ``episode_length`` (from
    ``episode_seconds``) and ``action_scale`` (from ``action_speed``). ``None``: those four fields as given (the
    paper's 60 Hz, 2 substeps, 300 steps, 0.1 m / 0.5 rad per step)."""
    physics_rate: float = 120.0
    """Physics steps per second with ``policy_rate`` [Hz]; must be a whole multiple of it."""
    episode_seconds: float = 5.0
    """Time limit with ``policy_rate`` [s]."""
    action_speed: tuple[float, float, float, float, float, float] = (6.0, 6.0, 6.0, 30.0, 30.0, 30.0)
    """Grip-site speed at action 1 with ``policy_rate`` (m/s, m/s, m/s, rad/s, rad/s, rad/s): ``action_scale`` is
    this divided by the rate (the default is the paper's 0.1 m and 0.5 rad per step at 60 Hz)."""
    physics_backend: str = "mujoco-warp"
    """``"mujoco-warp"``: Newton's MuJoCo-Warp solver, every world in one batch on the env's device (GPU or CPU);
    ``"mujoco-c"`` (experimental): the same MuJoCo model stepped by MuJoCo's C library, one world at a time on CPU
    threads (CPU only; about 8x faster there: benchmarks/RESULTS.md). Contacts, drives and solver settings are the
    same, but grasps hold under it only at ``scene.friction`` >= 3 (:class:`monopick.sim.physics.MuJoCoCPhysics`)."""
    physics_threads: int = 0
    """CPU threads of the ``"mujoco-c"`` backend; 0: torch's thread count (one per process under ``--gpus N``)."""
    solver_iterations: int = 20
    """MuJoCo-Warp's constraint solver iterations per substep (``benchmarks.fidelity`` trades them for speed)."""
    solver_ls_iterations: int = 10
    """... and line-search iterations per solver iteration."""
    solver_integrator: str = "implicitfast"
    """MuJoCo-Warp's integrator: ``"implicitfast"`` or ``"euler"``."""
    solver_cone: str = "elliptic"
    """Friction cone: ``"elliptic"`` (holds a grasp without slip) or ``"pyramidal"``."""
    action_scale: tuple[float, float, float, float, float, float] = (0.1, 0.1, 0.1, 0.5, 0.5, 0.5)
    """End-effector pose change per policy step at action 1: (m, m, m, rad, rad, rad)."""
    gripper: str = "binary"
    """How the last action entry drives the fingers. ``"binary"`` (the paper's): both open to ``finger_open`` when
    it is >= 0, else close to 0. ``"position"``: each finger's target is ``finger_open * (a + 1) / 2`` (a clipped
    to [-1, 1]), so actions of +-1 act as in ``"binary"`` and a release can be learned a little at a time."""
    ik_damping: float = 0.05
    """Damping of the differential IK (damped least squares)."""
    joint_noise: float = 0.0
    """Half-width of the uniform noise added to each arm joint at reset."""
    cube_xy_range: float = 0.25
    """Cube centres are drawn within +- this of the table centre along x and y."""
    cube_yaw_range: float = 0.785
    """Cube yaws are drawn within +- this."""
    min_cube_separation: float = 0.1626
    """Smallest xy distance between the two cube centres at reset."""
    reward: str = "paper"
    """``"paper"``: Algorithm 3 (:mod:`monopick.kernels.reward`, the weights and gains below); ``"staged"``:
    reach, then grasp-gated carry to the stack pose, then release and rest, each stage bounded and every step's
    reward in [-1, 0], so only a stack ends the penalties (:func:`monopick.kernels.reward.staged_reward`,
    docs/rewards.md)."""
    grasped_starts: float = 0.0
    """Share of episodes that begin with the white cube already closed in the gripper at the arm's start pose (set
    from the state, not by running the expert); ``info["start_grasped"]`` marks them. In [0, 1)."""
    stack_starts: float = 0.0
    """Share of episodes that begin at the stack pose: the white cube in the hand just above the purple one, the
    fingers anywhere from shut on it to fully open (set from the state: :mod:`monopick.sim.stack_starts`);
    ``info["start_stacked"]`` marks them, and ``info["start_grasped"]`` too. ``grasped_starts + stack_starts < 1``."""
    start_hand_offset: float = 0.0
    """Grasped and stack starts hold the white cube this far at most (uniform from 0) above the grip site along the
    hand's axis [m], as a grasp from the table holds it wherever the fingers closed; 0: at the grip site. (PPO that
    learned to let go of cubes held at the grip site kept its own table grasps, 8 mm higher, shut: issue #29.)"""
    success_settle_steps: int = 0
    """0: success is the one-step test of the paper's task (stack pose, gripper let go, purple cube on the table);
    k >= 1: that must hold with the white cube slower than ``settle_speed`` for k consecutive steps, so tossing
    the cube through the tolerance band is no stack (``success_bonus`` needs k >= 1)."""
    settle_speed: float = 0.02
    """Largest white-cube speed of a settled stack [m/s]."""
    reward_alpha: float = 10.0
    """Gain alpha of the distance term r_dis [1/m]."""
    reward_gamma: float = 10.0
    """Gain gamma of the align term r_ali [1/m]."""
    lift_clip: float = 1.0
    """Upper clip of the lift term (the paper clips at 1; the authors' code at 0.7)."""
    reward_weights: tuple[float, float, float, float] = (0.1, 1.5, 2.0, 26.0)
    """Weights (w_dis, w_lif, w_ali, w_sta) of the reward terms (the authors' constants)."""
    success_bonus: bool = False
    """Also pay, on the step that stacks, twice the most any step can pay (2 x 29.6 with the authors' weights,
    ``monopick.sim.kernel_params.success_bonus_rate``) per step left before the time limit, that step included. Then,
    for any discount in (0, 1], stacking now returns more than any way of going on without stacking and than
    stacking later (proof in :mod:`monopick.kernels.episode`). Needs the paper's reward with weights >= 0 and a
    settled stack (``success_settle_steps`` >= 1; the presets use 3), so a toss through the stack band earns no
    bonus. False: the paper's reward alone."""
    stack_xy_tol: float = 0.02
    """Stack pose: largest xy error between the cube centres."""
    stack_z_tol: float = 0.01
    """Stack pose: largest height error of the white cube."""
    hold_distance: float = 0.02
    """The white cube counts as held while its centre is this close to the grip site (and it is off the table)."""
    lift_min: float = 0.01
    """... and its bottom is at least this far above the table."""
    align_z_band: float = 0.05
    """Lift & align: the held cube's bottom is at most this far above the purple cube's top."""
    release_distance: float = 0.04
    """Stacked only once the grip site is at least this far from the white cube's centre (let go)."""
    max_body_speed: float = 50.0
    """A body faster than this [m/s] marks its world's physics as blown up (reset, counted)."""
    scene: SceneSpec = field(default_factory=SceneSpec)
    """Geometry, materials and drive gains; a dict of :class:`SceneSpec` fields (as saved in run files, or set by
    ``--env scene.FIELD=VALUE``) is turned into the spec with the other fields at their defaults."""

    def __post_init__(self) -> None:
        if isinstance(self.scene, dict):
            self.scene = scene_from_dict(self.scene)
        if self.policy_rate is None:
            return
        rate = float(self.policy_rate)
        if not rate > 0.0:
            raise ValueError(f"EnvConfig.policy_rate must be > 0 Hz, got {self.policy_rate}")
        substeps = self.physics_rate / rate
        if abs(substeps - round(substeps)) > 1e-6 or round(substeps) < 1:
            raise ValueError(
                f"EnvConfig.physics_rate {self.physics_rate} Hz must be a whole multiple of policy_rate {rate} Hz"
            )
        self.policy_dt = 1.0 / rate
        self.physics_substeps = round(substeps)
        self.episode_length = max(1, round(self.episode_seconds * rate))
        self.action_scale = tuple(float(v) / rate for v in self.action_speed)

    def resolved_device(self) -> str:
        """The device string after resolving ``None``."""
        return resolve_device(self.device)

    @property
    def render_size(self) -> int:
        """Side of the rendered image [px]: ``image_size`` plus the margin on both sides."""
        return self.image_size + 2 * self.image_margin

    @property
    def render_fov_deg(self) -> float:
        """Horizontal field of view of the rendered image [deg]: ``fov_deg`` widened by the margin at the same focal
        length in pixels, so that the centre ``image_size`` square sees what ``fov_deg`` does."""
        half = math.tan(math.radians(self.fov_deg) / 2.0) * self.render_size / self.image_size
        return math.degrees(2.0 * math.atan(half))

    def validate(self) -> None:
        """Raise ``TypeError`` / ``ValueError`` naming the first field that cannot work."""
        for name in ("num_envs", "seed", "image_size", "image_margin", "episode_length", "physics_substeps",
                     "solver_iterations", "solver_ls_iterations", "success_settle_steps"):  # fmt: skip
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise TypeError(f"EnvConfig.{name} must be an int, got {type(value).__name__} {value!r}")
        if self.num_envs < 1:
            raise ValueError(f"EnvConfig.num_envs must be >= 1, got {self.num_envs}")
        if not 8 <= self.image_size <= MAX_IMAGE_SIZE:
            raise ValueError(f"EnvConfig.image_size must be in [8, {MAX_IMAGE_SIZE}] px, got {self.image_size}")
        if not 0 <= self.image_margin <= (MAX_IMAGE_SIZE - self.image_size) // 2:
            raise ValueError(
                f"EnvConfig.image_margin must be in [0, {(MAX_IMAGE_SIZE - self.image_size) // 2}] px (the rendered "
                f"image at most {MAX_IMAGE_SIZE} px), got {self.image_margin}"
            )
        if self.episode_length < 1:
            raise ValueError(f"EnvConfig.episode_length must be >= 1, got {self.episode_length}")
        if self.physics_substeps < 1:
            raise ValueError(f"EnvConfig.physics_substeps must be >= 1, got {self.physics_substeps}")
        if self.solver_iterations < 1 or self.solver_ls_iterations < 1:
            raise ValueError(
                f"EnvConfig.solver_iterations and solver_ls_iterations must be >= 1, got {self.solver_iterations}, "
                f"{self.solver_ls_iterations}"
            )
        if self.solver_integrator not in ("implicitfast", "euler") or self.solver_cone not in ("elliptic", "pyramidal"):
            raise ValueError(
                f"EnvConfig.solver_integrator must be 'implicitfast' or 'euler' and solver_cone 'elliptic' or "
                f"'pyramidal', got {self.solver_integrator!r}, {self.solver_cone!r}"
            )
        if not 0.0 < self.fov_deg < 180.0:
            raise ValueError(f"EnvConfig.fov_deg must be in (0, 180), got {self.fov_deg}")
        if not self.policy_dt > 0.0:
            raise ValueError(f"EnvConfig.policy_dt must be > 0, got {self.policy_dt}")
        if not (self.reward_alpha > 0.0 and self.reward_gamma > 0.0):
            raise ValueError(
                f"EnvConfig.reward_alpha and reward_gamma must be > 0, got {self.reward_alpha}, {self.reward_gamma}"
            )
        if self.gripper not in GRIPPER_KINDS:
            raise ValueError(f"EnvConfig.gripper must be one of {GRIPPER_KINDS}, got {self.gripper!r}")
        if self.reward not in REWARD_KINDS:
            raise ValueError(f"EnvConfig.reward must be one of {REWARD_KINDS}, got {self.reward!r}")
        if not 0.0 <= self.grasped_starts < 1.0:
            raise ValueError(f"EnvConfig.grasped_starts must be in [0, 1), got {self.grasped_starts}")
        if not 0.0 <= self.start_hand_offset <= 0.5 * self.scene.white_size:
            raise ValueError(
                f"EnvConfig.start_hand_offset must be in [0, half the white cube's side], got {self.start_hand_offset}"
            )
        if not 0.0 <= self.stack_starts < 1.0 - self.grasped_starts:
            raise ValueError(
                f"EnvConfig.stack_starts must be in [0, 1 - grasped_starts), got {self.stack_starts} with "
                f"grasped_starts={self.grasped_starts}"
            )
        if self.success_settle_steps < 0:
            raise ValueError(f"EnvConfig.success_settle_steps must be >= 0, got {self.success_settle_steps}")
        if self.success_bonus and self.success_settle_steps < 1:
            raise ValueError(
                "EnvConfig.success_bonus needs a settled stack, success_settle_steps >= 1 (the presets use 3), got "
                f"{self.success_settle_steps}: with the one-step test a cube tossed through the stack band earns it"
            )
        if self.success_bonus and (self.reward != "paper" or min(self.reward_weights) < 0.0):
            raise ValueError(
                f"EnvConfig.success_bonus bounds Algorithm 3 with reward_weights >= 0: got reward={self.reward!r}, "
                f"reward_weights={self.reward_weights} (the staged reward needs no bonus)"
            )
        if self.physics_backend not in PHYSICS_BACKENDS:
            raise ValueError(
                f"EnvConfig.physics_backend must be one of {PHYSICS_BACKENDS}, got {self.physics_backend!r}"
            )
        if self.physics_backend == "mujoco-c" and self.resolved_device() != "cpu":
            raise ValueError(
                f"EnvConfig.physics_backend='mujoco-c' runs on the CPU, this env is on {self.resolved_device()!r}: "
                "use device='cpu' or physics_backend='mujoco-warp'"
            )
        if self.physics_threads < 0:
            raise ValueError(f"EnvConfig.physics_threads must be >= 0, got {self.physics_threads}")
        if self.renderer not in RENDERERS:
            raise ValueError(f"EnvConfig.renderer must be one of {RENDERERS}, got {self.renderer!r}")
        looks = ("none", *PERTURBATIONS)
        if self.appearance not in looks:
            raise ValueError(f"EnvConfig.appearance must be one of {looks}, got {self.appearance!r}")
        if not 0.0 <= self.appearance_strength <= 1.0:
            raise ValueError(f"EnvConfig.appearance_strength must be in [0, 1], got {self.appearance_strength}")
        try:
            parse_aspects(self.appearance_scaled)
        except ValueError as err:
            raise ValueError(f"EnvConfig.appearance_scaled: {err}") from None
        if not 0.0 < self.appearance_share <= 1.0:
            raise ValueError(f"EnvConfig.appearance_share must be in (0, 1], got {self.appearance_share}")
        if self.appearance != "none" and self.renderer != "warp":
            raise ValueError(f"EnvConfig.appearance={self.appearance!r} needs renderer='warp' (ours)")
        if (self.depth or self.shadows) and self.renderer != "warp":
            raise ValueError("EnvConfig.depth and EnvConfig.shadows need renderer='warp'")
        if len(self.action_scale) != 6 or len(self.reward_weights) != 4 or len(self.action_speed) != 6:
            raise ValueError("EnvConfig.action_scale and action_speed need 6 numbers and reward_weights 4")
        if 2.0 * self.cube_xy_range * 2**0.5 < self.min_cube_separation:
            raise ValueError(
                f"EnvConfig.min_cube_separation {self.min_cube_separation} m cannot be met within "
                f"cube_xy_range {self.cube_xy_range} m"
            )
        device = self.resolved_device()
        if device != "cpu" and not device.startswith("cuda"):
            raise ValueError(f"EnvConfig.device must be 'cpu', 'cuda' or 'cuda:K', got {device!r}")
        if device.startswith("cuda"):
            import warp as wp

            count = wp.get_cuda_device_count()
            ordinal = int(device.split(":")[1]) if ":" in device else 0
            if ordinal >= count:
                raise ValueError(
                    f"EnvConfig.device {device!r} is not available: this machine has {count} CUDA device(s)"
                )


def scene_from_dict(values: dict[str, Any]) -> SceneSpec:
    """A :class:`SceneSpec` from some of its fields (lists read back from files become tuples); ``ValueError``
    naming a field it does not have."""
    unknown = sorted(set(values) - {f.name for f in fields(SceneSpec)})
    if unknown:
        raise ValueError(f"SceneSpec has no field {unknown[0]!r}; its fields: {[f.name for f in fields(SceneSpec)]}")
    return SceneSpec(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})


def scene_overrides(scene: SceneSpec) -> dict[str, Any]:
    """The fields of ``scene`` that differ from the default scene's (what a run file keeps)."""
    default = SceneSpec()
    names = [f.name for f in fields(SceneSpec)]
    return {name: getattr(scene, name) for name in names if getattr(scene, name) != getattr(default, name)}


def merge_env_settings(settings: dict[str, Any], pairs: Iterable[tuple[str, Any]]) -> dict[str, Any]:
    """``settings`` (EnvConfig keyword arguments) updated by :func:`parse_env_setting` pairs; ``scene`` entries are
    merged field by field into the scene dict, so ``scene.friction`` keeps a preset's other scene fields."""
    merged = dict(settings)
    for name, value in pairs:
        if name == "scene":
            scene = merged.get("scene", {})
            merged["scene"] = {**(scene_overrides(scene) if isinstance(scene, SceneSpec) else scene), **value}
        else:
            merged[name] = value
    return merged


def parse_env_setting(text: str) -> tuple[str, Any]:
    """``"FIELD=VALUE"`` as an :class:`EnvConfig` field name and a value of that field's type: ``true`` / ``false``
    for flags, comma-separated numbers for tuples (``action_scale=0.03,0.03,0.03,0.2,0.2,0.2``);
    ``"scene.FIELD=VALUE"`` as ``("scene", {FIELD: value})`` for a :class:`SceneSpec` field (merge them with
    :func:`merge_env_settings`). ``ValueError`` naming the problem otherwise."""
    name, sep, raw = text.partition("=")
    name = name.strip().replace("-", "_")
    if name.startswith("scene."):
        scene_fields = {f.name for f in fields(SceneSpec)}
        field_name = name.removeprefix("scene.")
        if not sep or field_name not in scene_fields:
            raise ValueError(f"--env {text!r}: expected scene.FIELD=VALUE with FIELD one of {sorted(scene_fields)}")
        default = getattr(SceneSpec(), field_name)
        try:
            value = tuple(float(x) for x in raw.split(",")) if isinstance(default, tuple) else type(default)(raw)
        except ValueError:
            raise ValueError(f"--env {text!r}: {raw!r} is not a {type(default).__name__}") from None
        return "scene", {field_name: value}
    defaults = {f.name: f for f in fields(EnvConfig) if f.name != "scene"}
    if not sep or name not in defaults:
        raise ValueError(
            f"--env {text!r}: expected FIELD=VALUE with FIELD one of {sorted(defaults)} or scene.FIELD=VALUE"
        )
    default = EnvConfig().__getattribute__(name)
    try:
        if isinstance(default, bool):
            if raw.strip().lower() not in ("true", "false", "1", "0"):
                raise ValueError(raw)
            return name, raw.strip().lower() in ("true", "1")
        if isinstance(default, tuple):
            return name, tuple(float(x) for x in raw.split(","))
        if isinstance(default, str):
            return name, raw
        if default is None:  # an optional number (policy_rate) or device
            if raw.lower() == "none":
                return name, None
            return name, float(raw) if name == "policy_rate" else raw
        return name, type(default)(raw)
    except ValueError:
        raise ValueError(f"--env {text!r}: {raw!r} is not a {type(default).__name__}") from None
