"""Benchmarks of the ops, part of the installed package: the timer and machine limits
(:mod:`.timing`), the row builder (:mod:`.rows`), one section per op (named by the op
registry), the formulations they are measured against (:mod:`.alternatives`) and the
report (:mod:`.report`; ``python -m edgestereo_ops.bench``). The pytest-benchmark files
in the repository's ``bench/`` run the same cases."""
