"""The studies beyond the paper's own experiments, each in its module: `floors` (what no
forward model can beat on the simulator), `ablation` (the forward models compared on the
Fig. 2 page) and `method_or_model` (BBO and Ours with the simulator as their model)."""
