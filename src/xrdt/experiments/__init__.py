"""Experiments built from the library: the default end-to-end run (`xrdt demo`), the
closed-loop benchmark (`xrdt bench`, the paper's Table II in simulation), planner encounters for
benchmarks and tests, the ATLAS ablation (`xrdt ablation`, Table I) and ATLAS on ETH/UCY
(`xrdt ethucy`)."""
