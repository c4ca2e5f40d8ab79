"""Pictures of the scene: :mod:`.camera` (the env's camera back ends and the one third-person view),
:mod:`.raycaster` (the host side of our batched ray caster) and :mod:`.shape_slots` (which shapes each world's view
renders), :mod:`.perturbations` and :mod:`.appearance` (the named image perturbations and their per-world draws),
:mod:`.viz` (image mosaics, PNG files). It builds on Newton models and :mod:`monopick.kernels` only: nothing here
imports the env (:mod:`monopick.sim`) or anything above it.
"""
