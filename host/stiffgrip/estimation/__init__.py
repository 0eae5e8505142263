"""Estimation: the jaw position from encoder and camera (EKF and variants), stiffness fitting.

Modules, one job each:

- `config`: the one validated estimation config (TOML keys in cm/deg/px, SI fields inside);
- `models`: the paper's eqs. 2-6 (kinematics, camera, process, measurement Jacobian);
- `ekf`: `CompressionEKF`, the paper's EKF with gating, singularity handling and the variants
  selected by config (camera-offset state, gripper-compliance compensation);
- `particle`: `CompressionParticleFilter`, the non-Gaussian (quantised encoder) alternative;
- `estimators`: `make_jaw_estimator`, the config's choice between the two;
- `baselines`: encoder-only and image-only estimates (the paper's Figs. 6-7);
- `consistency`: NEES, NIS, chi-squared bands and the posterior Cramer-Rao bound;
- `rls`: the on-line recursive least-squares polynomial fit with forgetting, R^2 and band;
- `change`: the CUSUM stiffness-change detector and its false-alarm-rate threshold;
- `stiffness`: the stiffness curve (SI inside, the paper's cm/N at the edge) and eq. 7;
- `contact`: contact detection from force;
- `pipeline`: `StiffnessPipeline`, all of the above fed event by event, as a session does;
- `recording`: raw streams saved as .npz, and `replay` through the pipeline off-line.

Nothing is imported here, so importing one module does not pull in filterpy or scipy.
"""
