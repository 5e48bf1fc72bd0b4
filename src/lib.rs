//! langgrasp facade
