"""Floor-aware odometry: a calibration applied, offline over a log or live while recording."""

from floorcal.odometry.floor_aware import FloorAwareOdometry, OdometryError, OdometryState
from floorcal.odometry.offline import DecisionLag, OdometryRun, decision_lag, session_odometry

__all__ = [
    "DecisionLag",
    "FloorAwareOdometry",
    "OdometryError",
    "OdometryRun",
    "OdometryState",
    "decision_lag",
    "session_odometry",
]
