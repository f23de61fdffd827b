"""Experiments on the twin: training (``train``), evaluation of any controller against the baselines
(``evaluate``), the paper's studies (``studies``), learning benchmarks (``bench``) and their figures (``plots``)."""
