//! Where frames come from.

use crate::camera::RgbdFrame;
use crate::error::Result;

/// A source of RGB-D frames (a live camera, a simulator, a recording).
/// The pipeline captures a new frame before each step that looks at the scene.
pub trait FrameSource: Send + Sync {
    /// The current frame.
    fn capture(&self) -> Result<RgbdFrame>;
}

/// A recorded frame is a source that always shows the same scene.
impl FrameSource for RgbdFrame {
    fn capture(&self) -> Result<RgbdFrame> {
        Ok(self.clone())
    }
}

crate::forward_impls!(FrameSource {
    fn capture(&self) -> Result<RgbdFrame>;
});
