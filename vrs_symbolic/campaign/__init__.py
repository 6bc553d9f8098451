"""Robustness campaigns: many trials of a scenario under drawn variations, with intervals.

``variations``: what is varied and the draws of trial k from (seed, k); ``trials``: a trial as
a run and batched simulation; ``statistics``: Wilson and bootstrap intervals; ``executors``:
where the chunks of trials run (in-process, local processes, dask.distributed); ``runner``: the
checkpointed campaign that writes ``trials.csv`` and ``summary.json``; ``figures``: ECDF and
error against each varied parameter.
"""
