"""Training runs: presets (:mod:`.presets`), checkpoint and policy files (:mod:`.checkpoints`), the metrics log
(:mod:`.runlog`) and its curves (:mod:`.plots`), the scripted expert that DAgger distils and expert starts begin from
(:mod:`.expert`), and the loop (:mod:`.loop`). The ``monopick train`` command line (:mod:`monopick.train`) sits on
top; nothing here imports it."""
