"""Control on the measured arm: the marker integrity check, the curvature estimator, the
segment controllers (outer PI), the control stack the env runs, calibration through the
backend, and the paper's classical policy (PCC kinematics, Jacobian-transpose IK)."""

from softarm_gym.control.calibration import ArmCalibration, CalibrationSettings, calibrate
from softarm_gym.control.classical import ClassicalPolicy, IKSettings, RandomPolicy
from softarm_gym.control.loops import (
    CurvatureEstimator,
    EstimatorParams,
    IntegrityParams,
    MarkerIntegrity,
    OuterPIGains,
    SegmentController,
    StaticMap,
)

__all__ = [
    "StaticMap",
    "IntegrityParams",
    "MarkerIntegrity",
    "EstimatorParams",
    "CurvatureEstimator",
    "OuterPIGains",
    "SegmentController",
    "ArmCalibration",
    "CalibrationSettings",
    "calibrate",
    "ClassicalPolicy",
    "IKSettings",
    "RandomPolicy",
]
