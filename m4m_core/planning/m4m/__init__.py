"""M4M (paper Algorithm 1) and M4M-hat (paper §V).

Modules: `ports` (the stages the loop calls), `options`, `results`, `loop` (`plan_m4m` and the
M4M loop), `hat` (the M4M-hat loop), `run` (the state both loops share) and `stages` (the
project's planners bound to the ports). The concrete wiring is `m4m_core.wiring`.
"""
