//! Ground-truth instance and part label maps (what a simulator knows and a
//! hand-labelled recording may carry).

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// One object instance of a label map.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct InstanceLabel {
    /// Canonical object name.
    pub object: String,
}

/// One part of an instance.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PartLabel {
    /// The instance id (1-based index into [`GroundTruth::instances`]).
    pub instance: u16,
    /// Part name from the catalogue.
    pub part: String,
}

/// Per-pixel ground truth: which instance and which part each pixel shows.
///
/// `instance_ids[i] = 0` is background, `k > 0` is `instances[k - 1]`;
/// likewise `part_ids[i] = k > 0` is `parts[k - 1]`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct GroundTruth {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Instance id per pixel, row-major.
    pub instance_ids: Vec<u16>,
    /// Part id per pixel, row-major.
    pub part_ids: Vec<u16>,
    /// The instances.
    pub instances: Vec<InstanceLabel>,
    /// The parts.
    pub parts: Vec<PartLabel>,
}

impl GroundTruth {
    /// Checks sizes and that every id refers to an entry.
    pub fn validate(&self) -> Result<()> {
        let n = self.width as usize * self.height as usize;
        if self.instance_ids.len() != n || self.part_ids.len() != n {
            return Err(Error::invalid(
                "ground truth",
                "label map size differs from width × height",
            ));
        }
        if self
            .instance_ids
            .iter()
            .any(|&k| k as usize > self.instances.len())
            || self.part_ids.iter().any(|&k| k as usize > self.parts.len())
        {
            return Err(Error::invalid(
                "ground truth",
                "a pixel refers to an unknown label",
            ));
        }
        if self
            .parts
            .iter()
            .any(|p| p.instance == 0 || p.instance as usize > self.instances.len())
        {
            return Err(Error::invalid(
                "ground truth",
                "a part refers to an unknown instance",
            ));
        }
        Ok(())
    }
}
