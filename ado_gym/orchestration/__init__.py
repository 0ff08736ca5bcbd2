"""ADO, Adaptive Dynamics Orchestration: scoring the model library online.

Owns the executed history (``history``), counterfactual replay of its windows through
every model (``counterfactual``, ``windowing``), the paper's residual error e
(``residual``), the competence map E, V (global and per terrain cluster) and C
(``competence``), the reactive and proactive scores J and their argmin (``score``), the
latency each model's planning puts on the robot (``latency``, and ``profile`` that
measures it), and the orchestrated control cycle that runs all of it (``loop``). May
import layers 0-4, through ``planning``; nothing above (not the env, not the selectors).
"""
