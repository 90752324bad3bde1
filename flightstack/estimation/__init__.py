"""State estimation from the simulated sensors: an error-state EKF with PX4 EKF2's structure
(delayed fusion horizon, output predictor) and PX4's parameter names. Pure: no I/O, no clock."""
from flightstack.estimation.ekf import Ekf
from flightstack.estimation.params import PARAMS, EkfParams, ParamSpec
from flightstack.estimation.status import EkfStatus, Measurement, Reason, Source, Validity

__all__ = ["Ekf", "EkfParams", "EkfStatus", "Measurement", "PARAMS", "ParamSpec", "Reason", "Source", "Validity"]
