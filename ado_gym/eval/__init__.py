"""Evaluation: episodes of selectors on the env, logs, tables, sweeps and figures.

Owns the episode loop (``runner``), per-episode logs (``logs``), resumable batch runs in
worker processes (``batch``), metrics with confidence intervals (``metrics``), the
paper's tables (``compare``: Table I, ``adapt``: Table II, ``sweep/``: Table III and
Fig. 4a), ``drive`` and ``drive-table``, ``report`` and the figures (``plots``). May
import every layer below it; only the CLI imports it.
"""
