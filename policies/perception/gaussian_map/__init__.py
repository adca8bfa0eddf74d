"""3D Gaussian Splatting map with exact diagonal Fisher information (PyTorch and compiled numba kernels, CPU).

Modules: ``config`` (settings), ``cameras`` (camera batches, view checks), ``gaussians`` (the map),
``projection`` (map -> screen space, shared by both rasterisers), ``render_output`` (``RenderOutput``),
``render_torch`` (the pure-PyTorch reference rasteriser), ``raster_numba`` (the compiled rasteriser and its
Fisher kernels), ``backend`` (``render``: runs the backend ``RenderConfig.backend`` names), ``fisher`` (exact
diag(J^T J), H_D, FisherRF score), ``train`` (``GaussianMapper``: update after every view), ``points``
(grasp-model point sets), ``fidelity``, ``metrics`` and ``synthetic`` (test scenes). Each imports only modules
listed before it. ``render`` and ``kernel`` are deprecated aliases of the old layout. See
``docs/gaussian_map.md``. Observation-only: no pybullet.
"""
