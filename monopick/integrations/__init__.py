"""Adapters that let other trainers drive :class:`monopick.PickPlaceEnv`: rl_games (:mod:`.rl_games_vecenv`), rsl_rl
(:mod:`.rsl_rl_vecenv`) and skrl (:mod:`.skrl_wrapper`); Gymnasium's vector API is :mod:`monopick.gym`. Each needs
its library (``pip install monopick[rlgames]``, ``[rslrl]``, ``[skrl]``, ``[gym]``); nothing else in monopick
imports them."""
