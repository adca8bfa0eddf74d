"""3D Gaussian Splatting map with exact diagonal Fisher information (plain PyTorch, CPU).

Modules: ``config`` (settings), ``gaussians`` (the map), ``cameras`` (camera batches, view checks),
``render`` (differentiable rasteriser), ``fisher`` (exact diag(J^T J), H_D, FisherRF score),
``train`` (``GaussianMapper``: update after every view), ``points`` (grasp-model point sets),
``metrics`` and ``synthetic`` (test scenes). See ``docs/gaussian_map.md``. Observation-only: no pybullet.
"""
