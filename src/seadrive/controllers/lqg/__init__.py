"""The LQG drive controller: LQ state feedback with integral action and a steady-state Kalman
estimator per axis (synthesis, margins at the plant input, run time)."""
