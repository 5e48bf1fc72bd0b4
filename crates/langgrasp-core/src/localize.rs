//! Point cloud localization: frame + mask in, region (and context) cloud out.

use crate::camera::RgbdFrame;
use crate::cloud::PointCloud;
use crate::error::Result;
use crate::mask::Mask;

/// What a localizer produces.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Localization {
    /// The region of interest: grasps are sampled here.
    pub region: PointCloud,
    /// The cloud checked for collisions; `None` means the region itself (as
    /// in the paper's three strategies).
    pub context: Option<PointCloud>,
    /// Indices into `region.points` of the points on the requested object or
    /// part (the undilated mask); `None` means every region point is on it.
    /// Grasps must close on these points: the rest is context.
    pub target: Option<Vec<u32>>,
}

impl Localization {
    /// A localization whose region is all target and its own context.
    pub fn from_region(region: PointCloud) -> Self {
        Localization {
            region,
            context: None,
            target: None,
        }
    }
    /// The collision-check cloud.
    pub fn context_cloud(&self) -> &PointCloud {
        self.context.as_ref().unwrap_or(&self.region)
    }
    /// Whether region point `i` is on the target.
    pub fn is_target(&self, i: usize) -> bool {
        match &self.target {
            None => true,
            Some(t) => t.binary_search(&(i as u32)).is_ok(),
        }
    }
    /// Number of target points.
    pub fn target_len(&self) -> usize {
        self.target.as_ref().map_or(self.region.len(), Vec::len)
    }
}

/// A point cloud localization strategy (the paper's Table 4 compares them).
///
/// An empty mask or a mask with no valid depth gives an `Ok` localization
/// with an empty region: the caller decides what that means.
pub trait Localizer: Send + Sync {
    /// A short name for logs and tables (`expansion`, `mask`, ...).
    fn name(&self) -> &str;
    /// Localizes the masked object in the frame (camera frame output).
    fn localize(&self, frame: &RgbdFrame, mask: &Mask) -> Result<Localization>;
}

crate::forward_impls!(Localizer {
    fn name(&self) -> &str;
    fn localize(&self, frame: &RgbdFrame, mask: &Mask) -> Result<Localization>;
});
