//! Hand-eye calibration (AX = XB). Being written.
