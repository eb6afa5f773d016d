"""The shipped sweep specs (installed as cewrite_drake.sweep_specs): ``cewrite sweep NAME --out DIR`` runs one."""
