"""Studies over many runs: sweeps and their store, tuning, robustness, sensitivity, the paper comparison."""
