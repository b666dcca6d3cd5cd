"""State estimators: the paper's H-infinity Kalman filter, an EKF, gating."""
