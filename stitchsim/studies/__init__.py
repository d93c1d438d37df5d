"""Studies: many insertions summarised into one answer.

- ``table1``: the paper's Table 1 (unplanned, planned, counter-traction, with resolution
  errors); ``table2``: the shape of its Table 2 (open-loop benefit against model error);
- ``convergence``: the exit error at successively halved resolutions;
- ``robustness``: none / open-loop / closed-loop on sampled wrong tissue models;
- ``verdict``: what centre motion alone reaches (the stored centre-only verdicts);
- ``calibration``: the thickness calibrated on the paper's 10x10 error.

Parameter sweeps on local cores or a Dask cluster are ``stitchsim.sweep``.
"""
