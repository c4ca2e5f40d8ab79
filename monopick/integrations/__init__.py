"""Adapters that let other trainers drive :class:`monopick.PickPlaceEnv`: Gymnasium 1.x's single and vector APIs
(:mod:`.gym`, which registers the ``monopick/...`` ids), rl_games (:mod:`.rl_games_vecenv`), rsl_rl
(:mod:`.rsl_rl_vecenv`) and skrl (:mod:`.skrl_wrapper`). Each needs its library (``pip install monopick[gym]``,
``[rlgames]``, ``[rslrl]``, ``[skrl]``); nothing else in monopick imports them."""
