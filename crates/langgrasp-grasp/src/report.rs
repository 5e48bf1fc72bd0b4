//! Why a detection returned what it did: counts of the orientations tried,
//! of each reason one was given up, and of what the final selection did
//! with the rest ([`crate::AntipodalGraspDetector::detect_with_report`]).
//!
//! "No grasp found" says nothing a user can act on; the report does: a
//! target the camera barely sees (few target points), a neighbour leaving
//! no room (`Blocked`, `Empty` after a pre-shaped restart), an item wider
//! than the opening (`TooWide`), contacts outside the friction cone
//! (`WouldSlip`), or good candidates that all collide with the context.
//!
//! ```
//! use langgrasp_core::{GraspIntent, GraspPurpose, Localization, PointCloud};
//! use langgrasp_grasp::{AntipodalConfig, AntipodalGraspDetector};
//! use nalgebra::{Point3, Vector3};
//! // a 4 cm cube of points 4 mm apart, seen from above and in front
//! let mut pts = Vec::new();
//! for i in 0..=10 {
//!     for j in 0..=10 {
//!         let (a, b) = (-0.02 + 0.004 * i as f32, -0.02 + 0.004 * j as f32);
//!         pts.push(Point3::new(a, b, 0.04));
//!         pts.push(Point3::new(a, -0.02, 0.02 + b));
//!     }
//! }
//! let loc = Localization::from_region(PointCloud::from_points(pts));
//! let intent = GraspIntent {
//!     object: "box".into(),
//!     part: None,
//!     purpose: GraspPurpose::Pick,
//!     up: Vector3::z(),
//!     camera_position: Point3::new(0.0, -0.4, 0.4),
//!     user_position: None,
//! };
//! let det = AntipodalGraspDetector::new(AntipodalConfig::default()).unwrap();
//! let (grasps, report) = det.detect_with_report(&loc, &intent).unwrap();
//! assert_eq!(report.returned, grasps.len());
//! // every orientation tried is either a candidate or given up for a reason
//! let rejected: usize = report.rejected.iter().map(|(_, n)| n).sum();
//! assert_eq!(report.orientations, report.candidates + rejected);
//! println!("{report}");
//! ```

use std::fmt;

/// Why one orientation of the hand at a sample was given up (the steps of
/// [`crate::antipodal`]'s module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[non_exhaustive]
pub enum Rejection {
    /// The approach comes from below or from the camera's far side
    /// (`max_approach_up_deg`, `max_camera_angle_deg`).
    Unreachable,
    /// No palm position in front of the sample is free (step 4).
    Blocked,
    /// Nothing between the fingers, even with the hand pre-shaped to the
    /// target under the pads, or nothing under the pads themselves (steps
    /// 4, 5): a neighbour or the support stops the hand before it reaches
    /// the item.
    Empty,
    /// What lies between the fingers is wider than the opening, or the
    /// hidden side of a round item would make it so (steps 4, 5).
    TooWide,
    /// Fewer than `min_points` points between the fingers (step 6).
    TooFewPoints,
    /// Less than `min_target_fraction` of the content, or of a contact
    /// patch, on the target (step 6).
    OffTarget,
    /// Content reaching a finger: an edge pinched across (step 6).
    EdgePinch,
    /// The fingertips do not reach far enough past the first contact
    /// (`min_depth_m` and its support and part variants, step 6).
    TooShallow,
    /// The swept hand, or the one opened for an item's hidden side, would
    /// touch the support plane.
    TouchesSupport,
    /// A jaw behind the surface the camera sees, or facing nothing it
    /// could close on (step 6).
    NoContact,
    /// The hand opened for an item's hidden side meets something seen.
    HiddenSideBlocked,
    /// Contact normals outside the friction cone: the item would slip
    /// (`min_antipodal`, step 7).
    WouldSlip,
    /// A finger mostly behind surfaces the camera saw
    /// (`max_finger_occluded`, step 6).
    FingerOccluded,
    /// No valid grasp frame (degenerate axes).
    Degenerate,
}

impl Rejection {
    /// Every reason, in the order of the steps.
    pub const ALL: [Rejection; 14] = [
        Rejection::Unreachable,
        Rejection::Blocked,
        Rejection::Empty,
        Rejection::TooWide,
        Rejection::TooFewPoints,
        Rejection::OffTarget,
        Rejection::EdgePinch,
        Rejection::TooShallow,
        Rejection::TouchesSupport,
        Rejection::NoContact,
        Rejection::HiddenSideBlocked,
        Rejection::WouldSlip,
        Rejection::FingerOccluded,
        Rejection::Degenerate,
    ];

    /// A few words for the reason.
    pub fn describe(self) -> &'static str {
        match self {
            Rejection::Unreachable => "approach from below or behind",
            Rejection::Blocked => "no free palm position",
            Rejection::Empty => "nothing between the fingers",
            Rejection::TooWide => "wider than the opening",
            Rejection::TooFewPoints => "too few points between the fingers",
            Rejection::OffTarget => "mostly off the target",
            Rejection::EdgePinch => "an edge pinched across",
            Rejection::TooShallow => "fingertips not deep enough",
            Rejection::TouchesSupport => "touching the support",
            Rejection::NoContact => "a jaw with nothing to close on",
            Rejection::HiddenSideBlocked => "no room for the hidden side",
            Rejection::WouldSlip => "contacts outside the friction cone",
            Rejection::FingerOccluded => "a finger behind seen surfaces",
            Rejection::Degenerate => "degenerate frame",
        }
    }
}

impl fmt::Display for Rejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.describe())
    }
}

/// Per-reason counts of one sample or of many (summed).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct Tally {
    pub orientations: usize,
    pub rejected: [usize; Rejection::ALL.len()],
}

impl Tally {
    #[inline]
    pub(crate) fn reject(&mut self, r: Rejection) {
        self.rejected[r as usize] += 1;
    }

    pub(crate) fn add(&mut self, o: &Tally) {
        self.orientations += o.orientations;
        for (a, b) in self.rejected.iter_mut().zip(&o.rejected) {
            *a += b;
        }
    }
}

/// What one detection did (see the module docs).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct DetectionReport {
    /// Target points of the region, as seen.
    pub seen_target_points: usize,
    /// Target points after downsampling (0: too few seen to try anything).
    pub target_points: usize,
    /// Target points sampled.
    pub samples: usize,
    /// Hand orientations tried over all samples.
    pub orientations: usize,
    /// Orientations given up, by reason (only reasons that occurred, in
    /// the order of [`Rejection::ALL`]).
    pub rejected: Vec<(Rejection, usize)>,
    /// Orientations that became scored candidates.
    pub candidates: usize,
    /// Candidates dropped as duplicates of a better kept grasp (NMS).
    pub duplicates: usize,
    /// Candidates dropped because the swept gripper collides with the
    /// region, the context or the support.
    pub collisions: usize,
    /// Candidates never examined because `max_grasps` were kept first.
    pub unexamined: usize,
    /// Grasps returned.
    pub returned: usize,
}

impl DetectionReport {
    pub(crate) fn set_rejections(&mut self, t: &Tally) {
        self.orientations = t.orientations;
        self.rejected = Rejection::ALL
            .iter()
            .zip(&t.rejected)
            .filter(|(_, n)| **n > 0)
            .map(|(r, n)| (*r, *n))
            .collect();
    }

    /// How many orientations were given up for `reason`.
    pub fn count(&self, reason: Rejection) -> usize {
        self.rejected
            .iter()
            .find(|(r, _)| *r == reason)
            .map_or(0, |(_, n)| *n)
    }
}

impl fmt::Display for DetectionReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.samples == 0 {
            return write!(
                f,
                "{} target points seen, {} after downsampling: too few to sample",
                self.seen_target_points, self.target_points
            );
        }
        write!(
            f,
            "{} target points ({} seen), {} samples, {} orientations",
            self.target_points, self.seen_target_points, self.samples, self.orientations
        )?;
        let mut by_count = self.rejected.clone();
        by_count.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        for (i, (r, n)) in by_count.iter().enumerate() {
            write!(f, "{} {n} {r}", if i == 0 { ":" } else { "," })?;
        }
        if self.candidates == 0 {
            return f.write_str("; no candidates");
        }
        write!(
            f,
            "; {} candidates: {} duplicates, {} in collision",
            self.candidates, self.duplicates, self.collisions
        )?;
        if self.unexamined > 0 {
            write!(f, ", {} not examined", self.unexamined)?;
        }
        write!(f, "; {} returned", self.returned)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `Tally` indexes its counts by the discriminant: `ALL` lists every
    /// reason once, in declaration order, each with its own words.
    #[test]
    fn every_reason_has_its_slot_and_words() {
        let mut words = std::collections::HashSet::new();
        for (i, r) in Rejection::ALL.iter().enumerate() {
            assert_eq!(*r as usize, i, "{r:?}");
            assert!(words.insert(r.describe()), "{r:?} shares its words");
        }
        let mut t = Tally {
            orientations: 3,
            ..Tally::default()
        };
        t.reject(Rejection::WouldSlip);
        t.reject(Rejection::WouldSlip);
        t.reject(Rejection::Unreachable);
        let mut sum = Tally::default();
        sum.add(&t);
        sum.add(&t);
        let mut r = DetectionReport {
            samples: 1,
            ..DetectionReport::default()
        };
        r.set_rejections(&sum);
        assert_eq!(r.orientations, 6);
        assert_eq!(
            r.rejected,
            vec![(Rejection::Unreachable, 2), (Rejection::WouldSlip, 4)]
        );
        assert_eq!(r.count(Rejection::WouldSlip), 4);
        assert_eq!(r.count(Rejection::Blocked), 0);
        // most frequent first in the sentence
        let text = r.to_string();
        let (a, b) = (text.find("friction").unwrap(), text.find("below").unwrap());
        assert!(a < b, "{text}");
    }
}
