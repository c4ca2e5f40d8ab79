"""The simulation: :mod:`.config` (``EnvConfig`` and the names of its choices; a leaf that loads no simulator) and
:mod:`.scene_spec` (one world's geometry, plain data); :mod:`.scene` (the batched Newton model), :mod:`.physics`
(MuJoCo-Warp or MuJoCo's C library), :mod:`.kinematics` (the grip site's kinematics), :mod:`.kernel_params` (the
kernels' constants), :mod:`.buffers` (the env's output tensors), :mod:`.action_check` (non-finite actions) and
:mod:`.env` (``PickPlaceEnv``, the step's stages in order); on top of the env, :mod:`.frames` (frame stacking) and
:mod:`.video` (episode videos). It renders through :mod:`monopick.render` and launches :mod:`monopick.kernels`;
nothing here imports the learning code or the applications.
"""
