"""The parts of :mod:`edgestereo.train`, one concern per module: the data stream
(:mod:`.data`), what each stage trains and one optimisation step (:mod:`.stages`), the
stage loop and the whole run (:mod:`.run`), validation (:mod:`.validation`), logs
(:mod:`.log`), random states, signals and stop reasons (:mod:`.state`)."""
