"""Training runs: presets (:mod:`.presets`), checkpoint and policy files (:mod:`.checkpoints`), the metrics log
(:mod:`.runlog`) and the loop (:mod:`.loop`). The ``monopick train`` command line (:mod:`monopick.train`) sits on top;
nothing here imports it."""
