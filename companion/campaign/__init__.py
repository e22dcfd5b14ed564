"""Monte-Carlo test campaigns: many dispersed scripted flights (``towcable fly``) on Dask distributed.

spec.py            campaign spec TOML (params/campaigns/*.toml): loading and one-line validation errors
dispersion.py      distributions sampled reproducibly from (seed, run index, variable)
scenario_writer.py each run's dispersed scenario files in DIR/runs/NNNN/
runner.py          one run = one `towcable fly` subprocess (timeout, result parsing, one retry)
executor.py        Dask LocalCluster or --scheduler; per-run result.json; resume
results.py         runs.csv, summary.json, figures, progress bar
"""
