//! The default detector: geometric antipodal grasp sampling on the region
//! cloud, in the spirit of GPD's candidate generation and Dex-Net's
//! antipodal sampler, fast enough for a CPU.
//!
//! # Algorithm
//!
//! 1. **Preprocess.** The target points and the other region points are
//!    voxel-downsampled separately (`voxel_m`, `langgrasp_pcl::voxel_downsample`)
//!    so target membership survives; normals are estimated on the result
//!    (`langgrasp_pcl::estimate_normals`, oriented toward the camera) unless
//!    the region brings its own. The obstacle cloud is the downsampled
//!    region plus the downsampled context; its points off the support
//!    (below) near the target fill a uniform grid for the samples'
//!    fixed-radius neighbourhoods (the `near` module). With
//!    `support_plane`, the support under the target (table top, shelf
//!    board) is fitted with RANSAC on the up-facing non-target points (and
//!    the context) and refitted by trimmed least squares; its points
//!    (height below a noise band, in a neighbourhood whose median height
//!    is below half the band, so a thin
//!    part lying on it stays an obstacle) are dropped and the plane is an
//!    exact obstacle instead: every gripper box stays `support_clearance_m`
//!    above it, so a top-down hand on a low item stops with its
//!    fingertips just above the table (the math is in the `support`
//!    module's docs). The raw region and context also fill a depth buffer
//!    of what the camera saw (the `freespace` module). With `walls`, the
//!    faces of vertical boards are looked for among the region's points
//!    off the support and more than 8 mm from the target (a cabinet's back
//!    and side walls, seen in strips beside the target): each is continued
//!    where the camera saw no free space (the `walls` module).
//! 2. **Sample.** `samples` target points spread over the target are drawn
//!    with a ChaCha8 generator seeded by `seed` (deterministic): a cubic
//!    grid is sized to have about `samples` occupied cells, and one point
//!    of each of `samples` of them is taken (random draws bunch up; spread
//!    ones cover the part with fewer samples). At a sample `p` the normal is
//!    averaged over its face (neighbours within `smooth_radius_m` agreeing
//!    within 30°) and snapped to `up` within `snap_up_deg` of it, levelled
//!    within `snap_up_deg` of the horizontal (top faces are approached
//!    straight down, side faces closed on level); the local frame is that
//!    `n` and the principal axis `a` of the target points within half the
//!    opening whose normals agree with `n` within 30° (the face's long
//!    direction; the handle's axis on an elongated part).
//! 3. **Orientations.** Closing axes `x` in the tangent plane at `rolls`
//!    angles starting from `n × a` (perpendicular to the axis, which closes
//!    a cylinder through its axis); approach `z = −n` tilted about `x` by
//!    each of `tilts_deg` (tilting about the closing axis keeps the jaws
//!    perpendicular to the faces they close on; with `camera_side_tilts`,
//!    of a `±θ` pair only the one toward the camera). With `antipodal_pairs`,
//!    Dex-Net's family too: the sample is one contact and the jaws close
//!    along its inward normal `x = −n` (its friction cone is then met
//!    exactly), approaching from above (the projection of `−up`, tilted
//!    by `tilts_deg` about `x`) and along the camera ray; the opposite
//!    contact is wherever the content ends, and its normal is scored.
//!    With `top_down_family`, at a sample on the upper side of a low item
//!    (normal 25°–60° from `up`, at most 4 cm above the support plane):
//!    `z = −up`, `x` level and across the horizontal part of `a` (a pen or a
//!    handle lying on the table, whose side normals give no top-down hand).
//! 4. **Placement and deepening.** In the hand frame (origin `p`), only
//!    points in the finger-width slab `|y| ≤ h/2 + m` matter, from one
//!    finger length behind `p` (farther obstacles on the approach are left
//!    to the swept check of step 8) to the fingertips. With the hand
//!    open to `W = max_opening_m` and centred on `p`, the palm front `b` is
//!    pushed forward as deep as possible while collision-free:
//!    `b = min( min_{|x−c| ≤ w/2+t+m} z − m ,  min_{w/2−m ≤ |x−c| ≤ w/2+t+m} z − L − m )`
//!    (`t` finger thickness, `L` finger length, `m` the clearance): nothing
//!    may lie in front of the palm's cross-section up to `b`, nor on the
//!    finger columns up to the fingertips `b + L`. The points between the
//!    fingers (`|x − c| < w/2 − m`, `b + m < z ≤ b + L`) are the content.
//!    The hand is then re-centred on the content's extent
//!    `c = (x_min + x_max)/2`, its opening shrunk to
//!    `w = min(x_max − x_min + 2·width_margin_m, W)`, and the deepening
//!    repeated (twice). With a support plane `h(q) = n·q + d`, `b` is also
//!    capped so that the lowest fingertip corner stays at `h ≥ clearance`:
//!    for `z·n < 0`,
//!    `b ≤ (h(p) + min((c ∓ (w/2 + t))·x·n) − (h_f/2)|y·n| − clearance)/(−z·n) − L`;
//!    a grasp so capped needs only `min_support_depth_m` of depth, and it
//!    opens by `support_width_margin_m` instead of `width_margin_m` past
//!    the content on the side of a jaw the camera saw (step 5): its
//!    fingers reach down among whatever else lies on the support, where a
//!    neighbour a little past the region's rim goes unseen, so every
//!    millimetre of opening beyond the item is a risk. (Past a jaw not
//!    seen, the item's hidden side, a carrot's far flank, may go on
//!    further than step 5 allows: the full margin stays there.)
//!    When the hand open to `W` finds no content (a neighbour, or a tilted
//!    hand's fingertip near the support, stops it first), it starts once
//!    more pre-shaped to the target under the pads: `c`, `w` from the
//!    extent along `x` of the run of them around the sample, split at any
//!    gap of `t + 2m` or more (room for a finger: a pinch across one side
//!    of a scissors' finger loop, not the whole loop), plus
//!    `width_margin_m` a side.
//!    With a part of an object asked for (one with other parts in the
//!    catalogue, or any object outside it): let `z_t` be the deepest
//!    target point under the pads between the fingers; when at least
//!    three points of *another part* (region points farther than 4 mm from
//!    every target point: not the part's own edge mislabelled by the mask)
//!    lie there deeper than `z_t + part_overrun_m`, the fingertips stop at
//!    `b + L ≤ z_t + part_overrun_m` (the pads would meet that other part
//!    first: a bowl's body under its rim) and the grasp needs only
//!    `min_part_depth_m` of depth. So they stop, too, when more than half
//!    of the points sampled on either pad past `z_t + part_overrun_m`
//!    (3 across it, 3 along it) lie behind a surface the camera saw: past
//!    the part is what the camera could not see (a bowl's inside behind
//!    its near rim), where the rest of the object may be. Neither stop
//!    applies to a part whose `z_t + part_overrun_m` lies less than
//!    2.5 cm above the support: the parts of an item lying on the
//!    support lie side by side, what is seen under a low part's top edge
//!    is its own side (left off by a mask eroded at the outline: a knife's
//!    handle seen from straight above), and the space beside it that its
//!    top hides from the camera is its shadow.
//! 5. **Contacts**, the way the judge of a real trial closes the pads: at
//!    each jaw the content inside the pad's footprint (`|y| ≤ h/2`) within
//!    `contact_band_m` of its extreme `x` is the contact patch. Its
//!    side-facing points (`|n·z| < 0.85`, not facing the palm) give the
//!    contact point (their centroid) and normal (their mean, with the lean
//!    along `z` taken out: the camera sees the side of a round item up to
//!    its silhouette, whose normals lean toward the palm, while the pad
//!    meets the extreme, level with `x`; not when the extreme is within
//!    3 mm of the fingertips, where the pad's edge meets a still-widening
//!    item: a pen on the table, widest 4 mm above them, is met level). A jaw
//!    is *seen* when some side-facing normal is within 45° of its outward
//!    direction. A round item goes on past what was seen by `r·(1 − cos θ)`
//!    (`θ` the smallest angle between a contact normal and the jaw's
//!    outward direction, `r = extent / (cos θ_l + cos θ_r)` the radius of a
//!    round section through the seen extremes; nothing, and `cos θ = 1`,
//!    when all normals are turned by more than 70°, a box's edge), and an
//!    unseen jaw's surface by at least 2 mm (where it lies is known only to
//!    a voxel: a box's far face beyond the edge of its top): the hand is
//!    opened and re-centred for that, with each side's margin (step 4)
//!    past it, and must still be free there; a hand stopped by the support
//!    stops higher by what the wider hand needs to keep its clearance
//!    above it, if it is still deep enough (the content between the
//!    fingers is not counted again), where any other hand is rejected.
//! 6. **Filter.** At least `min_points` content points, fingertips at least
//!    `min_depth_m` past the first contact, no jaw whose contact normals all
//!    face the other jaw (`max_inner_cos`: that finger would be inside the
//!    object, behind the visible surface), a share of at least
//!    `min_target_fraction` of the content and of each contact patch on
//!    the target, a point within 4 mm of a target point counting as the
//!    target's (mask edges are where segmentation and dilation mislabel
//!    points: on a thin part, a scissors loop or a screwdriver's shaft,
//!    half of what the camera sees of it), content ending at least
//!    `m + 0.5 mm` inside both fingers (content up to a finger goes on past
//!    it: an edge pinched across),
//!    no unseen jaw whose contacts are the deep end of the content (a face
//!    met head-on and running along the closing axis: nothing there for
//!    that pad), no finger more than `max_finger_occluded` behind surfaces
//!    the camera saw, by at most `occluder_depth_m` (in the item, or in
//!    what it hides; further behind is unknown space behind something
//!    standing well in front), approach not from
//!    below (`max_approach_up_deg`) nor from the far side of the camera
//!    (`max_camera_angle_deg`), an antipodal term (step 7) of at least
//!    `min_antipodal`.
//! 7. **Score** (each term in `[0, 1]`, weighted by [`ScoreWeights`]):
//!    - antipodal: the contact line `ℓ` joins the two contact points (a
//!      jaw not seen is put level with the other); a seen jaw's normal at
//!      angle `θ` to `∓ℓ` scores `q = 1` up to `atan μ − friction_margin_deg`,
//!      falling linearly to 0 at `atan μ + friction_falloff_deg`, times two
//!      factors for contacts that are no faces: the patch's normals agree
//!      (mean resultant length 0.75 → 0, 0.93 → 1: not across an edge) and
//!      it spans the pad (0.25 → 0, 0.55 → 1 of the pad's width: not a
//!      corner met by a pad turned across it). The term is the mean over
//!      the jaws; an unseen jaw gets `unseen_credit` times the seen one's
//!      (none when its normals turn toward the other jaw: the edge of what
//!      was seen of a round item, which goes on under that finger); with
//!      neither jaw seen (a low box's sides, the camera above) the term is
//!      half the smaller credit; an unseen jaw at a box's edge (a flat,
//!      level top seen up to it, the hand closing level) pushes on the
//!      hidden vertical face under the edge, whose normal is level and
//!      square to the edge line (the content's outline across the pad):
//!      the term is multiplied by `q` of that normal against the closing
//!      axis (0 for a pinch across a corner, pushing on two faces at 45°);
//!    - centring: `1 − |x̄ − c| / (w/2)` for the content's mean `x̄`;
//!    - support: `½ min(1, n / 3·min_points) + ½ min(1, depth / (L − m))`;
//!    - approach: `g·(1 − z·up)/2 + (1 − g)·(1 + z·r̂)/2` with `r̂` the ray
//!      from the camera to `p` and `g = gravity_share`: from above, and
//!      from the camera's side;
//!    - visibility: the share of the swept gripper (sample points on every
//!      box) not behind a surface the camera saw: a finger in the shadow of
//!      the item may be inside it, or in whatever the item hides (scored
//!      for the best candidates by the other terms only; the rest count as
//!      unseen).
//!
//!    A tilted approach (any but the family's base, `θ ≠ 0`), or a hand
//!    whose closing axis is out of level by more than about 10°
//!    (`|x·up| > 0.17`), closing on content no wider than
//!    `thin_tilt_width_m` loses `thin_tilt_penalty`: on a thin wall or rod
//!    (a roll of tape, a cup's wall, a mug's handle) its pads lean across
//!    the wall's top edge and its fingertips cut the curved wall below,
//!    where the untilted, level pinch closes flat on both faces; the tilt
//!    still wins where the untilted hand finds nothing. (The closing axis
//!    leaves the level where a family's base is tilted itself: the normal
//!    estimated on a narrow rim blends its top with the wall below, and a
//!    hand along it pinches with one pad on the rim's edge and the other
//!    lower down; in the simulated Table 5 those pinches slipped off cups
//!    and tapes and hit mugs by their handles.)
//! 8. **Select** ([`crate::select`]): the intent re-ranks the good grasps;
//!    then in rank order each candidate is suppressed if it duplicates a
//!    kept grasp ([`crate::nms()`]), else checked against the whole swept
//!    gripper model ([`crate::collision`], the part of the approach path
//!    beyond the local neighbourhood included) with the downsampled
//!    obstacles and the margin, once more against the full-resolution
//!    context with no margin (both binned in grids: a query visits only the
//!    cells along each box), and against the walls, until `max_grasps` are
//!    kept.

use crate::collision::{CollisionChecker, build_tree};
use crate::error::GraspError;
use crate::freespace::{FreeSpace, estimate_pitch, finger_occluded, occluded_share};
use crate::near::NearGrid;
use crate::post::{Finish, finish};
use crate::report::{DetectionReport, Rejection, Tally};
use crate::select::TaskConfig;
use crate::support::Support;
use crate::walls::Wall;
use kiddo::SquaredEuclidean;
use langgrasp_core::{Error, Grasp, GraspDetector, GraspIntent, Gripper, Localization, PointCloud};
use nalgebra::{Point3, Vector3};
use rand::seq::index::sample;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// Fewest other-part points between the fingers, beyond a part's deepest
/// seen point, that stop the fingertips there (step 4).
const PART_BEYOND_POINTS: usize = 3;
/// Cosines of the largest and least angles between a sample's normal and
/// `up` for the top-down family (60° and 25°: nearer to `up`, the roll
/// family's approaches about `−n` already come from nearly straight above).
const TOP_DOWN_COS: (f32, f32) = (0.5, 0.906);
/// Highest a sample may lie above the support for the top-down family (a
/// low item; a taller one is closed on from its sides), metres.
const TOP_DOWN_MAX_HEIGHT_M: f32 = 0.04;
/// A part whose seen bottom is lower than this above the support lies on
/// it: what the camera could not see beside it is its shadow, not more of
/// the object (step 4's part cap), metres.
const LOW_PART_M: f32 = 0.025;
/// A non-target point this far from every target point belongs to another
/// part or item (nearer, it is the target's own edge mislabelled by the
/// mask), metres.
const PART_GAP_M: f32 = 0.004;
/// Least distance from the target of the points walls are fitted on
/// ([`crate::walls`]), metres: the target's own flank, outside a mask
/// eroded by the segmenter, is no wall.
const WALL_GAP_M: f32 = 0.008;
/// A jaw's extreme this near the fingertips (along the approach) is at
/// them: the item may widen on past the pad's edge, metres.
const LEVEL_TIP_M: f32 = 0.003;
/// An approach this near its family's base (cosine) is the base itself,
/// not a tilt of it (`thin_tilt_penalty`).
const TILT_BASE_COS: f32 = 0.9999;
/// A closing axis further out of level than this (sine, about 10°) tilts
/// the pads on a thin wall too (`thin_tilt_penalty`).
const THIN_LEVEL_SIN: f32 = 0.17;
/// The least the hand opens past what was seen at an unobserved jaw (its
/// surface was not seen: where it lies is known only to a voxel), metres.
const UNSEEN_MARGIN_M: f32 = 0.002;

/// Weights of the score terms (they need not sum to 1; the score is
/// divided by their sum).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScoreWeights {
    /// Antipodal quality of the two contacts.
    pub antipodal: f32,
    /// Centring of the content between the jaws.
    pub centring: f32,
    /// Contact support: content points and finger depth.
    pub support: f32,
    /// Approach direction (against gravity, from the camera's side).
    pub approach: f32,
    /// Share of the swept gripper in space the camera saw to be free.
    pub visibility: f32,
}

impl Default for ScoreWeights {
    fn default() -> Self {
        ScoreWeights {
            antipodal: 0.6,
            centring: 0.1,
            support: 0.1,
            approach: 0.4,
            visibility: 0.3,
        }
    }
}

/// Configuration of [`AntipodalGraspDetector`]. See the module docs for
/// what each value does.
#[derive(Debug, Clone, PartialEq)]
pub struct AntipodalConfig {
    /// Gripper geometry.
    pub gripper: Gripper,
    /// Voxel edge for downsampling region and context, metres.
    pub voxel_m: f32,
    /// Neighbours for normal estimation (when the region has no normals).
    pub normal_neighbours: usize,
    /// Sampled target points.
    pub samples: usize,
    /// Radius over which a sample's normal is averaged (same-face
    /// neighbours only) before the hand frame is built, metres.
    pub smooth_radius_m: f32,
    /// A smoothed normal within this angle of `up` is taken as `up` (top
    /// faces are approached straight down), one within this angle of the
    /// horizontal is levelled (side faces are closed on level), degrees;
    /// 0 disables.
    pub snap_up_deg: f32,
    /// Closing-axis angles per sample, spread over 180°.
    pub rolls: usize,
    /// Approach tilts about the closing axis, degrees from `−n`.
    pub tilts_deg: Vec<f32>,
    /// Of two opposite tilts (`±θ`), try only the one toward the camera
    /// (the approach term prefers it, and the camera saw that side).
    pub camera_side_tilts: bool,
    /// Also sample the antipodal family: closing along the sample's inward
    /// normal (the sample is one contact), approaching from above (tilted
    /// by `tilts_deg` about the closing axis) and along the camera ray.
    pub antipodal_pairs: bool,
    /// Also approach straight down at samples on the upper side of a low
    /// item (normal 25° to 60° from `up`, at most 4 cm above the support
    /// plane), closing level across the local principal
    /// axis: the grasp of a pen or a handle lying on the table, whose side
    /// normals point away from `up`.
    pub top_down_family: bool,
    /// Friction coefficient μ of the friction cone (half-angle `atan μ`).
    pub friction_coef: f32,
    /// Collision clearance around every gripper box, metres.
    pub clearance_m: f32,
    /// Extra opening on each side of the content, metres.
    pub width_margin_m: f32,
    /// Extra opening past the content, on the side of a jaw the camera
    /// saw, for a hand whose fingertips stop just above the support (an
    /// item lying on it, closed on from above): its fingers reach down
    /// among whatever else lies there, so it opens less beyond the item
    /// than `width_margin_m` (kept past a jaw not seen), metres.
    pub support_width_margin_m: f32,
    /// Approach path swept back from the palm, metres.
    pub approach_sweep_m: f32,
    /// Fit a support plane (table, shelf) under the target and treat it
    /// analytically (step 1 of the module docs).
    pub support_plane: bool,
    /// Look for the walls beside the target (a cabinet's boards, seen in
    /// strips around it) and keep the gripper out of them where the camera
    /// saw no free space (step 1 of the module docs).
    pub walls: bool,
    /// Least and most height band above the support plane whose points are
    /// the support itself (the band is `3σ̂` of the plane's residuals,
    /// clamped to these), metres.
    pub support_band_m: (f32, f32),
    /// Least height of every gripper box above the support plane, metres.
    pub support_clearance_m: f32,
    /// Least depth past the first contact when the support plane stops
    /// the fingertips (low items lying on it), metres.
    pub min_support_depth_m: f32,
    /// Fewest (downsampled) points between the fingers.
    pub min_points: usize,
    /// Least distance the fingertips must reach past the first contact, metres.
    pub min_depth_m: f32,
    /// Least share of the points between the fingers on the target.
    pub min_target_fraction: f32,
    /// With a part asked for: when other region points (the rest of the
    /// object) lie between the fingers beyond the part's deepest seen point,
    /// the fingertips stop `part_overrun_m` past that point (the pads would
    /// meet the other part first), metres; the grasp then needs only
    /// `min_part_depth_m` of depth.
    pub part_overrun_m: f32,
    /// Least depth past the first contact of a grasp stopped at the end of
    /// its part, metres.
    pub min_part_depth_m: f32,
    /// Width of the contact band at each jaw for the antipodal test, metres.
    pub contact_band_m: f32,
    /// Margin inside the friction cone: a contact normal within
    /// `atan μ − margin` of the contact line scores 1, degrees.
    pub friction_margin_deg: f32,
    /// Beyond the friction cone the contact's score falls to 0 over this
    /// many degrees.
    pub friction_falloff_deg: f32,
    /// Share of the seen jaw's contact quality credited to a jaw whose
    /// contact the camera does not see (in `[0, 1]`).
    pub unseen_credit: f32,
    /// Least antipodal term (score step 6) of a kept candidate: below it
    /// the contact normals are mostly outside the friction cone and the
    /// item would slip.
    pub min_antipodal: f32,
    /// A jaw is refused when every contact normal in its band points toward
    /// the other jaw with a cosine above this (the finger would be inside
    /// the object, behind the surface the camera sees).
    pub max_inner_cos: f32,
    /// Largest share of a finger (at the grasp) behind surfaces the camera
    /// saw (in `[0, 1]`; 1 disables the test).
    pub max_finger_occluded: f32,
    /// How far behind a seen surface (along the view axis) a hidden finger
    /// point counts as occluded, in what hides it; one further behind is
    /// in unknown space behind something well in front of the grasp (a
    /// mug before a roll of tape), and not counted, metres.
    pub occluder_depth_m: f32,
    /// Score taken off a tilted approach (not its family's base), or a hand
    /// closing more than 10° out of level, on content no wider than
    /// `thin_tilt_width_m` (in `[0, 1]`; 0 disables).
    pub thin_tilt_penalty: f32,
    /// Widest opening at which `thin_tilt_penalty` applies, metres.
    pub thin_tilt_width_m: f32,
    /// Largest angle the approach may point above the horizontal, degrees.
    pub max_approach_up_deg: f32,
    /// Largest angle between the approach and the camera ray, degrees.
    pub max_camera_angle_deg: f32,
    /// Share of the approach term given to gravity (the rest to the camera).
    pub gravity_share: f32,
    /// Score weights.
    pub weights: ScoreWeights,
    /// Task-aware selection.
    pub task: TaskConfig,
    /// NMS: grasps closer than this (and than `nms_angle_deg`) are duplicates.
    pub nms_distance_m: f32,
    /// NMS angle threshold, degrees.
    pub nms_angle_deg: f32,
    /// Most grasps returned.
    pub max_grasps: usize,
    /// Seed of the sampler.
    pub seed: u64,
}

impl Default for AntipodalConfig {
    fn default() -> Self {
        AntipodalConfig {
            gripper: Gripper::default(),
            voxel_m: 0.003,
            normal_neighbours: 12,
            samples: 160,
            smooth_radius_m: 0.008,
            snap_up_deg: 10.0,
            rolls: 2,
            tilts_deg: vec![0.0, 30.0, -30.0],
            camera_side_tilts: true,
            antipodal_pairs: true,
            top_down_family: true,
            friction_coef: 0.4,
            clearance_m: 0.0015,
            width_margin_m: 0.007,
            support_width_margin_m: 0.004,
            approach_sweep_m: 0.105,
            support_plane: true,
            walls: true,
            support_band_m: (0.005, 0.008),
            support_clearance_m: 0.002,
            min_support_depth_m: 0.004,
            min_points: 8,
            min_depth_m: 0.01,
            min_target_fraction: 0.5,
            part_overrun_m: 0.001,
            min_part_depth_m: 0.005,
            contact_band_m: 0.006,
            friction_margin_deg: 5.0,
            friction_falloff_deg: 15.0,
            unseen_credit: 0.5,
            min_antipodal: 0.05,
            max_inner_cos: 0.3,
            max_finger_occluded: 0.3,
            occluder_depth_m: 0.12,
            thin_tilt_penalty: 0.05,
            thin_tilt_width_m: 0.04,
            max_approach_up_deg: 20.0,
            max_camera_angle_deg: 100.0,
            gravity_share: 0.7,
            weights: ScoreWeights::default(),
            task: TaskConfig::default(),
            nms_distance_m: 0.02,
            nms_angle_deg: 30.0,
            max_grasps: 20,
            seed: 0,
        }
    }
}

impl AntipodalConfig {
    /// Checks every value is in its domain.
    ///
    /// # Errors
    /// [`GraspError::InvalidConfig`] naming the first bad field.
    pub fn validate(&self) -> Result<(), GraspError> {
        self.gripper
            .validate()
            .map_err(|e| GraspError::config("gripper", e.to_string()))?;
        let pos = |name: &'static str, v: f32| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(GraspError::config(
                    name,
                    format!("{v} must be finite and positive"),
                ))
            }
        };
        let nonneg = |name: &'static str, v: f32| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(GraspError::config(
                    name,
                    format!("{v} must be finite and non-negative"),
                ))
            }
        };
        pos("voxel_m", self.voxel_m)?;
        pos("friction_coef", self.friction_coef)?;
        pos("contact_band_m", self.contact_band_m)?;
        pos("nms_angle_deg", self.nms_angle_deg)?;
        nonneg("clearance_m", self.clearance_m)?;
        nonneg("friction_margin_deg", self.friction_margin_deg)?;
        nonneg("smooth_radius_m", self.smooth_radius_m)?;
        nonneg("snap_up_deg", self.snap_up_deg)?;
        pos("friction_falloff_deg", self.friction_falloff_deg)?;
        nonneg("width_margin_m", self.width_margin_m)?;
        nonneg("support_width_margin_m", self.support_width_margin_m)?;
        nonneg("approach_sweep_m", self.approach_sweep_m)?;
        nonneg("min_depth_m", self.min_depth_m)?;
        nonneg("support_clearance_m", self.support_clearance_m)?;
        nonneg("min_support_depth_m", self.min_support_depth_m)?;
        nonneg("part_overrun_m", self.part_overrun_m)?;
        nonneg("min_part_depth_m", self.min_part_depth_m)?;
        let (b0, b1) = self.support_band_m;
        if !(b0.is_finite() && b1.is_finite() && b0 >= 0.0 && b0 <= b1) {
            return Err(GraspError::config(
                "support_band_m",
                format!("({b0}, {b1}) must be finite with 0 ≤ least ≤ most"),
            ));
        }
        nonneg("nms_distance_m", self.nms_distance_m)?;
        nonneg("occluder_depth_m", self.occluder_depth_m)?;
        nonneg("thin_tilt_width_m", self.thin_tilt_width_m)?;
        if self.width_margin_m <= self.clearance_m {
            return Err(GraspError::config(
                "width_margin_m",
                "must exceed clearance_m (the outermost contacts must stay clear of the fingers)",
            ));
        }
        if self.support_width_margin_m <= self.clearance_m {
            return Err(GraspError::config(
                "support_width_margin_m",
                "must exceed clearance_m (the outermost contacts must stay clear of the fingers)",
            ));
        }
        if self.min_depth_m >= self.gripper.finger_length_m - self.clearance_m {
            return Err(GraspError::config(
                "min_depth_m",
                "must be shorter than the finger length minus the clearance",
            ));
        }
        if 2.0 * self.width_margin_m >= self.gripper.max_opening_m {
            return Err(GraspError::config("width_margin_m", "leaves no opening"));
        }
        if 2.0 * self.support_width_margin_m >= self.gripper.max_opening_m {
            return Err(GraspError::config(
                "support_width_margin_m",
                "leaves no opening",
            ));
        }
        for (name, v) in [
            ("max_approach_up_deg", self.max_approach_up_deg),
            ("max_camera_angle_deg", self.max_camera_angle_deg),
        ] {
            if !(v.is_finite() && (-90.0..=180.0).contains(&v)) {
                return Err(GraspError::config(
                    name,
                    format!("{v} is not an angle in [-90, 180]"),
                ));
            }
        }
        for (name, v) in [
            ("max_inner_cos", self.max_inner_cos),
            ("min_target_fraction", self.min_target_fraction),
            ("min_antipodal", self.min_antipodal),
            ("unseen_credit", self.unseen_credit),
            ("max_finger_occluded", self.max_finger_occluded),
            ("thin_tilt_penalty", self.thin_tilt_penalty),
            ("gravity_share", self.gravity_share),
        ] {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return Err(GraspError::config(name, format!("{v} is not in [0, 1]")));
            }
        }
        let w = self.weights;
        let ws = [w.antipodal, w.centring, w.support, w.approach, w.visibility];
        if ws.iter().any(|v| !(v.is_finite() && *v >= 0.0)) || ws.iter().sum::<f32>() <= 0.0 {
            return Err(GraspError::config(
                "weights",
                "must be finite, non-negative and not all zero",
            ));
        }
        if self.normal_neighbours < 3 {
            return Err(GraspError::config("normal_neighbours", "needs at least 3"));
        }
        if self.samples == 0 || self.rolls == 0 || self.max_grasps == 0 {
            return Err(GraspError::config(
                "samples/rolls/max_grasps",
                "must be at least 1",
            ));
        }
        if self.samples > 1_000_000 || self.rolls > 360 || self.tilts_deg.len() > 64 {
            return Err(GraspError::config(
                "samples/rolls/tilts_deg",
                "implausibly many (samples ≤ 1e6, rolls ≤ 360, tilts ≤ 64)",
            ));
        }
        if self.tilts_deg.is_empty()
            || self
                .tilts_deg
                .iter()
                .any(|t| !(t.is_finite() && t.abs() < 90.0))
        {
            return Err(GraspError::config(
                "tilts_deg",
                "needs at least one finite tilt strictly inside (-90°, 90°)",
            ));
        }
        self.task.validate()
    }
}

/// Candidates (best first by every other term) whose visibility term is
/// computed.
const VISIBILITY_EVALUATED: usize = 256;

/// A candidate before selection.
#[derive(Debug, Clone)]
pub(crate) struct Candidate {
    pub(crate) grasp: Grasp,
    pub(crate) quality: f32,
}

/// The geometric antipodal detector (the default [`GraspDetector`]).
#[derive(Debug, Clone)]
pub struct AntipodalGraspDetector {
    config: AntipodalConfig,
}

impl AntipodalGraspDetector {
    /// A detector with a validated configuration.
    ///
    /// # Errors
    /// [`GraspError::InvalidConfig`] when the configuration is invalid.
    pub fn new(config: AntipodalConfig) -> Result<Self, GraspError> {
        config.validate()?;
        Ok(AntipodalGraspDetector { config })
    }

    /// The configuration.
    pub fn config(&self) -> &AntipodalConfig {
        &self.config
    }

    /// A copy with another seed.
    pub fn with_seed(&self, seed: u64) -> Self {
        let mut d = self.clone();
        d.config.seed = seed;
        d
    }

    /// Detection with this crate's error type (see [`GraspDetector::detect`]).
    ///
    /// # Errors
    /// [`GraspError::InvalidInput`] for an invalid cloud, target index or
    /// intent; [`GraspError::Pcl`] when downsampling or normals fail.
    pub fn detect_grasps(
        &self,
        loc: &Localization,
        intent: &GraspIntent,
    ) -> Result<Vec<Grasp>, GraspError> {
        self.detect_with_report(loc, intent).map(|(g, _)| g)
    }

    /// Detection, with a [`DetectionReport`] of what it tried and why each
    /// orientation it gave up was given up (the same grasps as
    /// [`AntipodalGraspDetector::detect_grasps`]).
    ///
    /// # Errors
    /// As [`AntipodalGraspDetector::detect_grasps`].
    pub fn detect_with_report(
        &self,
        loc: &Localization,
        intent: &GraspIntent,
    ) -> Result<(Vec<Grasp>, DetectionReport), GraspError> {
        let cfg = &self.config;
        let intent = crate::select::checked_intent(intent)?;
        let is_target = crate::select::target_mask(loc)?;
        let prep = Prepared::new(cfg, loc, &is_target, &intent)?;
        let mut report = DetectionReport {
            seen_target_points: is_target.iter().filter(|t| **t).count(),
            ..DetectionReport::default()
        };
        let Some(prep) = prep else {
            return Ok((Vec::new(), report));
        };
        report.target_points = prep.n_target;
        let (mut cands, tally, samples) = prep.candidates(cfg, &intent);
        report.samples = samples;
        report.set_rejections(&tally);
        report.candidates = cands.len();
        // best first; ties keep the deterministic generation order
        cands.sort_by(|a, b| b.quality.total_cmp(&a.quality));
        if let Some(fs) = &prep.free {
            // the visibility term (scored 1 so far) of the best
            // `VISIBILITY_EVALUATED` by that bound; the rest are taken as
            // unseen (they fall below every evaluated one they bounded)
            let w = cfg.weights;
            let share =
                w.visibility / (w.antipodal + w.centring + w.support + w.approach + w.visibility);
            let n = cands.len().min(VISIBILITY_EVALUATED);
            for c in &mut cands[..n] {
                c.quality -=
                    share * occluded_share(fs, &c.grasp, &cfg.gripper, cfg.approach_sweep_m);
                c.grasp.score = c.quality;
            }
            for c in &mut cands[n..] {
                c.quality -= share;
                c.grasp.score = c.quality;
            }
            cands.sort_by(|a, b| b.quality.total_cmp(&a.quality));
        }
        let free: Vec<Point3<f32>> = prep
            .obstacles
            .iter()
            .zip(&prep.on_support)
            .filter(|(_, s)| !**s)
            .map(|(p, _)| *p)
            .collect();
        let checker = CollisionChecker::new(
            free,
            cfg.gripper,
            cfg.approach_sweep_m,
            cfg.clearance_m * 0.5,
        );
        let fin = Finish {
            gripper: &cfg.gripper,
            sweep_m: cfg.approach_sweep_m,
            nms_distance_m: cfg.nms_distance_m,
            nms_angle_rad: cfg.nms_angle_deg.to_radians(),
            max_grasps: cfg.max_grasps,
            task: &cfg.task,
            support: prep.support,
            bounds: Some(prep.reach_bounds(cfg)),
            walls: &prep.walls,
            free: prep.free.as_ref(),
        };
        let (grasps, stats) = finish(cands, &fin, &checker, loc, &intent);
        report.duplicates = stats.duplicates;
        report.collisions = stats.collisions;
        report.unexamined = stats.unexamined;
        report.returned = grasps.len();
        Ok((grasps, report))
    }
}

impl GraspDetector for AntipodalGraspDetector {
    fn name(&self) -> &str {
        "antipodal"
    }
    fn detect(
        &self,
        localization: &Localization,
        intent: &GraspIntent,
    ) -> langgrasp_core::Result<Vec<Grasp>> {
        self.detect_grasps(localization, intent)
            .map_err(Error::from)
    }
    fn explain_empty(&self, localization: &Localization, intent: &GraspIntent) -> Option<String> {
        self.detect_with_report(localization, intent)
            .ok()
            .map(|(_, r)| r.to_string())
    }
}

/// The downsampled clouds and trees of one detection.
struct Prepared {
    /// Downsampled region: target points first.
    work: Vec<Point3<f32>>,
    normals: Vec<Vector3<f32>>,
    n_target: usize,
    /// `work` followed by the downsampled context (when there is one).
    obstacles: Vec<Point3<f32>>,
    /// Per obstacle: part of the support surface (ignored as a point).
    on_support: Vec<bool>,
    support: Option<Support>,
    /// The obstacles off the support, for the samples' neighbourhoods.
    near: NearGrid,
    /// What the camera saw to be free.
    free: Option<FreeSpace>,
    /// Walls beside the target (the `walls` module).
    walls: Vec<Wall>,
    /// Per work point: a non-target point farther than [`PART_GAP_M`] from
    /// every target point (another part of the object, or another item);
    /// nearer ones are the target's own edge, mislabelled by the mask.
    far: Vec<bool>,
    /// A part of an object that has others is asked for: the fingertips
    /// stop where it ends (step 4).
    proper_part: bool,
}

/// A neighbour in a family's frame: along the closing axis, and along its
/// base frame's `y0`, `z0`.
#[derive(Clone, Copy, Default)]
struct FamilyPoint {
    x: f32,
    u: f32,
    v: f32,
    idx: u32,
}

/// Which of a family's points can lie in the hand slab of one of its
/// approaches (step 4 of the module docs): within `reach_x` of the closing
/// axis, and, turned by one of the approaches, within `reach_y` of the
/// hand's midplane and short of `z_far` along the approach.
struct SlabFilter {
    reach_x: f32,
    reach_y: f32,
    z_far: f32,
}

impl SlabFilter {
    /// Writes the points of `src` that may lie in the slab of one of the
    /// approach `turns` (`(c, s)`: `y = c·u + s·v`, `z = c·v − s·u`) to
    /// the front of `out`, in order; returns how many. Branch-free: every
    /// point is written, the kept ones advance the length (`out` is at
    /// least as long as `src`). The slab test is [`SlabFilter::turned`],
    /// the approach loop's own, so that loop finds the same points in the
    /// shorter list.
    fn compact(
        &self,
        out: &mut [FamilyPoint],
        turns: &[(f32, f32)],
        src: impl Iterator<Item = FamilyPoint>,
    ) -> usize {
        match turns {
            [] => 0,
            [a] => self.compact_n(out, [*a], src),
            [a, b] => self.compact_n(out, [*a, *b], src),
            [a, b, c] => self.compact_n(out, [*a, *b, *c], src),
            // (more approaches than the defaults give: only the closing
            // axis is tested here)
            _ => self.compact_n(out, [], src),
        }
    }

    /// `q`'s `y` and `z` in the hand frame of the approach turned by
    /// `(c, s)` from the family's base, and whether it lies in that hand's
    /// slab (the one test of both this filter and the approach loop).
    #[inline(always)]
    fn turned(&self, q: &FamilyPoint, c: f32, sn: f32) -> (f32, f32, bool) {
        let yy = c * q.u + sn * q.v;
        let zz = c * q.v - sn * q.u;
        (yy, zz, (yy.abs() <= self.reach_y) & (zz < self.z_far))
    }

    #[inline(always)]
    fn compact_n<const N: usize>(
        &self,
        out: &mut [FamilyPoint],
        turns: [(f32, f32); N],
        src: impl Iterator<Item = FamilyPoint>,
    ) -> usize {
        let mut kept = 0;
        for q in src {
            let mut slab = N == 0;
            for &(c, sn) in &turns {
                slab |= self.turned(&q, c, sn).2;
            }
            out[kept] = q;
            kept += usize::from((q.x.abs() <= self.reach_x) & slab);
        }
        kept
    }
}

/// A point of the hand slab: position in the hand frame and its index.
#[derive(Clone, Copy, Default)]
struct SlabPoint {
    x: f32,
    y: f32,
    z: f32,
    idx: u32,
}

impl Prepared {
    fn new(
        cfg: &AntipodalConfig,
        loc: &Localization,
        is_target: &[bool],
        intent: &GraspIntent,
    ) -> Result<Option<Prepared>, GraspError> {
        let region = &loc.region;
        let (mut ti, mut oi) = (Vec::new(), Vec::new());
        for (i, &t) in is_target.iter().enumerate() {
            if t { ti.push(i) } else { oi.push(i) }
        }
        if ti.len() < cfg.min_points {
            return Ok(None);
        }
        let strip = |idx: &[usize]| {
            let mut c = region.select(idx);
            c.colors = None;
            c.pixels = None;
            c
        };
        let td = langgrasp_pcl::voxel_downsample(&strip(&ti), cfg.voxel_m)?;
        let od = langgrasp_pcl::voxel_downsample(&strip(&oi), cfg.voxel_m)?;
        let n_target = td.len();
        if n_target < cfg.min_points {
            return Ok(None);
        }
        let mut work = PointCloud::from_points(td.points);
        work.points.extend_from_slice(&od.points);
        match (td.normals, od.normals) {
            (Some(mut a), Some(b)) => {
                a.extend_from_slice(&b);
                work.normals = Some(a);
            }
            _ => {
                langgrasp_pcl::estimate_normals(
                    &mut work,
                    cfg.normal_neighbours,
                    intent.camera_position,
                )?;
            }
        }
        let normals = work.normals.take().unwrap_or_default();
        if normals.len() != work.points.len() {
            return Err(GraspError::input(
                "region",
                "normal channel length mismatch",
            ));
        }
        let mut obstacles = work.points.clone();
        if let Some(ctx) = &loc.context {
            let c = PointCloud::from_points(ctx.points.clone());
            let cd = langgrasp_pcl::voxel_downsample(&c, cfg.voxel_m)?;
            obstacles.extend_from_slice(&cd.points);
        }
        if obstacles.len() > u32::MAX as usize {
            return Err(GraspError::input("context", "more than u32::MAX points"));
        }
        let support = if cfg.support_plane {
            // candidates: region points facing up (walls and the sides of
            // neighbours would win RANSAC in a narrow ring) and the context
            let cos_face = 30f32.to_radians().cos();
            let up_facing: Vec<Point3<f32>> = obstacles[n_target..]
                .iter()
                .enumerate()
                .filter(|(k, _)| {
                    normals
                        .get(n_target + k)
                        .is_none_or(|n| n.dot(&intent.up) >= cos_face)
                })
                .map(|(_, p)| *p)
                .collect();
            Support::fit(
                &up_facing,
                &obstacles[..n_target],
                &intent.up,
                cfg.support_band_m.0,
                cfg.support_band_m.1,
                cfg.support_clearance_m,
            )
        } else {
            None
        };
        let on_support: Vec<bool> = match &support {
            Some(s) => support_points(s, &obstacles, cfg.voxel_m),
            None => vec![false; obstacles.len()],
        };
        let near = {
            let (_, _, r) = hand_reach(cfg);
            let bounds = widened(&work.points[..n_target], r * 1.001 + 1e-4);
            NearGrid::new(&obstacles, |i| !on_support[i], bounds, r)
        };
        let free = {
            let t = &work.points[..n_target];
            let mut ranges: Vec<f32> = t
                .iter()
                .map(|p| (p - intent.camera_position).norm())
                .collect();
            let mid = ranges.len() / 2;
            let (_, med, _) = ranges.select_nth_unstable_by(mid, f32::total_cmp);
            let pitch = estimate_pitch(ti.len(), n_target, cfg.voxel_m, *med);
            let observed = region
                .points
                .iter()
                .chain(loc.context.iter().flat_map(|c| c.points.iter()));
            let g = &cfg.gripper;
            let reach = g.max_opening_m + g.finger_length_m + g.palm_depth_m + cfg.approach_sweep_m;
            FreeSpace::new(
                intent.camera_position,
                t,
                observed,
                pitch,
                2.5,
                reach,
                cfg.voxel_m,
            )
        };
        // a part of an object that has others (a one-part object's "part"
        // is the whole object; an object outside the catalogue is trusted)
        let proper_part = intent.part.is_some()
            && langgrasp_core::catalog::object(&intent.object).is_none_or(|o| o.parts.len() > 1);
        // squared distance of each work point to the nearest target point
        // (0 on the target)
        let gap2: Vec<f32> = if work.points.len() == n_target {
            vec![0.0; n_target]
        } else {
            let ttree = build_tree(&work.points[..n_target]);
            work.points
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    if i < n_target {
                        0.0
                    } else {
                        ttree
                            .nearest_one::<SquaredEuclidean>(&[p.x, p.y, p.z])
                            .distance
                    }
                })
                .collect()
        };
        let far: Vec<bool> = gap2.iter().map(|d| *d > PART_GAP_M * PART_GAP_M).collect();
        let walls = if cfg.walls {
            let cands: Vec<(Point3<f32>, Vector3<f32>)> = (n_target..work.points.len())
                .filter(|&i| gap2[i] > WALL_GAP_M * WALL_GAP_M && !on_support[i])
                .map(|i| (work.points[i], normals[i]))
                .collect();
            Wall::fit(&cands, &work.points[..n_target], &intent.up)
        } else {
            Vec::new()
        };
        Ok(Some(Prepared {
            walls,
            work: work.points,
            normals,
            n_target,
            obstacles,
            on_support,
            support,
            near,
            free,
            far,
            proper_part,
        }))
    }

    /// The target's bounding box widened by the farthest any part of a
    /// grasp's swept gripper can be from a target point.
    fn reach_bounds(&self, cfg: &AntipodalConfig) -> (Vector3<f32>, Vector3<f32>) {
        let g = &cfg.gripper;
        let reach = g.max_opening_m
            + g.finger_thickness_m
            + g.finger_width_m
            + g.finger_length_m
            + g.palm_depth_m
            + cfg.approach_sweep_m;
        widened(&self.work[..self.n_target], reach)
    }

    /// The scored candidates, the per-reason counts of the orientations
    /// given up, and the number of samples.
    fn candidates(
        &self,
        cfg: &AntipodalConfig,
        intent: &GraspIntent,
    ) -> (Vec<Candidate>, Tally, usize) {
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        let picks: Vec<usize> = if cfg.samples >= self.n_target {
            (0..self.n_target).collect()
        } else {
            spread_samples(
                &self.work[..self.n_target],
                cfg.samples,
                cfg.voxel_m,
                &mut rng,
            )
        };
        let (reach_x, reach_y, r_near) = hand_reach(cfg);
        let ctx = SampleCtx {
            cfg,
            intent,
            r_near2: r_near * r_near,
            reach_x,
            reach_y,
            tilts: cfg
                .tilts_deg
                .iter()
                .map(|t| {
                    let r = t.to_radians();
                    // a tilt whose opposite is also asked for may be pruned
                    let paired = *t != 0.0 && cfg.tilts_deg.iter().any(|u| *u == -*t);
                    (r.cos(), r.sin(), paired && cfg.camera_side_tilts)
                })
                .collect(),
        };
        let per_sample: Vec<(Vec<Candidate>, Tally)> = picks
            .par_iter()
            .map(|&i| {
                let mut t = Tally::default();
                (self.at_sample(&ctx, i, &mut t), t)
            })
            .collect();
        let mut tally = Tally::default();
        let mut out = Vec::with_capacity(per_sample.iter().map(|(c, _)| c.len()).sum());
        for (c, t) in per_sample {
            out.extend(c);
            tally.add(&t);
        }
        (out, tally, picks.len())
    }

    /// The candidates at sample `i`; what became of every orientation tried
    /// there is added to `tally`.
    fn at_sample(&self, s: &SampleCtx<'_>, i: usize, tally: &mut Tally) -> Vec<Candidate> {
        let cfg = s.cfg;
        if self.on_support[i] {
            return Vec::new();
        }
        let p = self.work[i];
        let n = self.normals[i];
        let Some(n) = n.try_normalize(1e-6) else {
            return Vec::new();
        };
        // every obstacle within reach of a hand at p (off the support), in
        // one query; the target among them within half the opening frames
        // the sample
        let mut neigh: Vec<(Vector3<f32>, u32)> = Vec::with_capacity(1024);
        self.near.within(&p, s.r_near2, &mut neigh);
        let r_axis = cfg.gripper.max_opening_m * 0.5;
        let r_axis2 = r_axis * r_axis;
        let n_target = self.n_target as u32;
        // (branch-free compaction, as the families' below: the two passes
        // over the target nearby then walk a list a fraction as long)
        let mut near_target = vec![(Vector3::zeros(), 0u32); neigh.len()];
        let mut kept = 0;
        for &(d, idx) in &neigh {
            near_target[kept] = (d, idx);
            kept += usize::from((idx < n_target) & (d.norm_squared() <= r_axis2));
        }
        near_target.truncate(kept);
        let local = || near_target.iter();
        // the normal smoothed over the face nearby (neighbours within
        // `smooth_radius_m` whose normals agree within 30°), snapped to `up`
        // when it is within `snap_up_deg` of it (levelled when within that
        // of the horizontal)
        let cos30 = 30f32.to_radians().cos();
        let r_s2 = cfg.smooth_radius_m * cfg.smooth_radius_m;
        let mut n_sum = Vector3::zeros();
        for (d, idx) in local() {
            let nq = self.normals[*idx as usize];
            if d.norm_squared() <= r_s2 && nq.dot(&n) > cos30 {
                n_sum += nq;
            }
        }
        let mut n = n_sum.try_normalize(1e-6).unwrap_or(n);
        let snap = cfg.snap_up_deg.to_radians();
        let nu = n.dot(&s.intent.up);
        if nu >= snap.cos() {
            n = s.intent.up;
        } else if nu.abs() <= snap.sin()
            && let Some(h) = (n - s.intent.up * nu).try_normalize(1e-6)
        {
            // a side face: level, so the jaws closing along it stay level
            n = h;
        }
        // principal axis of the target within half the opening, on the same
        // face only: neighbours whose normals agree within 30°
        let axis = principal_axis(
            local()
                .filter(|(_, idx)| self.normals[*idx as usize].dot(&n) > cos30)
                .map(|(d, _)| Point3::from(*d)),
        );
        let mut t1 = n.cross(&axis);
        if t1.norm() < 0.3 {
            // axis (nearly) along the normal: any tangent will do
            t1 = n.cross(&if n.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            });
        }
        let t1 = t1.normalize();
        let t2 = n.cross(&t1);
        let ray = (p - s.intent.camera_position)
            .try_normalize(1e-9)
            .unwrap_or(Vector3::z());
        let mut out = Vec::new();
        // (filled once: the compactions below overwrite a prefix and keep
        // its length)
        let mut filtered = vec![FamilyPoint::default(); neigh.len()];
        let mut slab = vec![SlabPoint::default(); neigh.len()];
        // (closing axis, base approach, approach axes) families; every
        // approach of a family is a turn of its base about the closing axis
        #[allow(clippy::type_complexity)]
        let mut families: Vec<(
            Vector3<f32>,
            Vector3<f32>,
            Vec<Vector3<f32>>,
            Option<(f32, f32)>,
        )> = Vec::new();
        let a0 = -n;
        for k in 0..cfg.rolls {
            let phi = std::f32::consts::PI * k as f32 / cfg.rolls as f32;
            let x = t1 * phi.cos() + t2 * phi.sin();
            let xa = x.cross(&a0);
            let toward = xa.dot(&ray);
            families.push((
                x,
                a0,
                s.tilts
                    .iter()
                    .filter(|&&(_, sn, prune)| !prune || sn * toward >= 0.0)
                    .map(|&(c, sn, _)| a0 * c + xa * sn)
                    .collect(),
                Some((phi.cos(), phi.sin())),
            ));
        }
        if cfg.antipodal_pairs {
            // the sample is the left contact: closing along its inward normal
            let x = -n;
            let perp = |v: Vector3<f32>| (v - x * v.dot(&x)).try_normalize(0.3);
            if let Some(z0) = perp(-s.intent.up).or_else(|| perp(ray)) {
                let xz = x.cross(&z0);
                let toward = xz.dot(&ray);
                let mut zs: Vec<Vector3<f32>> = s
                    .tilts
                    .iter()
                    .filter(|&&(_, sn, prune)| !prune || sn * toward >= 0.0)
                    .map(|&(c, sn, _)| z0 * c + xz * sn)
                    .collect();
                if let Some(z1) = perp(ray)
                    && zs.iter().all(|z| z.dot(&z1) < 15f32.to_radians().cos())
                {
                    zs.push(z1);
                }
                families.push((x, z0, zs, None));
            }
        }
        if cfg.top_down_family
            && nu < TOP_DOWN_COS.1
            && nu >= TOP_DOWN_COS.0
            && self
                .support
                .as_ref()
                .is_some_and(|sp| sp.height(&p) <= TOP_DOWN_MAX_HEIGHT_M)
            && let Some(ah) = (axis - s.intent.up * axis.dot(&s.intent.up)).try_normalize(0.3)
        {
            // the upper side of a low, long item (a pen, a handle lying on
            // the table): straight down, closing level across its axis
            let x = s.intent.up.cross(&ah);
            families.push((x, -s.intent.up, vec![-s.intent.up], None));
        }
        let up_lim = cfg.max_approach_up_deg.to_radians().sin();
        let cam_lim = cfg.max_camera_angle_deg.to_radians().cos();
        // the reachability gates (the families' slab filter and the
        // approach loop both ask)
        let reachable = |z: &Vector3<f32>| z.dot(&s.intent.up) <= up_lim && z.dot(&ray) >= cam_lim;
        // nothing at or beyond the fingertips of a hand whose palm is in
        // front of p matters (the palm front is at most `−m`)
        let z_far = cfg.gripper.finger_length_m;
        // the neighbours along t1, t2 and a0 = −n, once for every roll family
        let base: Vec<[f32; 3]> = if cfg.rolls > 0 {
            neigh
                .iter()
                .map(|(d, _)| [d.dot(&t1), d.dot(&t2), d.dot(&a0)])
                .collect()
        } else {
            Vec::new()
        };
        // (counted in locals, added to `tally` once: updating it through the
        // reference inside the loop cost about 3 % of a detection, returning
        // the counts with the candidates by value about 8 %)
        let mut local = Tally::default();
        let mut tried = 0usize;
        for (x, z0, zs, roll) in families {
            // coordinates along the closing axis and the family's base frame
            // (y0, z0); an approach z = c·z0 − s·y0 then has
            // y = c·u + s·v and z = c·v − s·u
            let y0 = z0.cross(&x);
            // the reachable approaches' turns (c, s) of the base frame; a
            // point is kept for the family only if it lies in the slab of
            // one of them (the slabs are strips through p in the (y0, z0)
            // plane: most of the neighbourhood is in none of them)
            let turns: Vec<(f32, f32)> = zs
                .iter()
                .filter(|z| reachable(z))
                .map(|z| (z.dot(&z0), -z.dot(&y0)))
                .collect();
            let slabs = SlabFilter {
                reach_x: s.reach_x,
                reach_y: s.reach_y,
                z_far,
            };
            let kept = match roll {
                // a roll family: x = cφ·t1 + sφ·t2, z0 = a0, y0 = sφ·t1 − cφ·t2
                Some((cp, sp)) => slabs.compact(
                    &mut filtered,
                    &turns,
                    base.iter()
                        .zip(&neigh)
                        .map(|(&[a, b, v], &(_, idx))| FamilyPoint {
                            x: cp * a + sp * b,
                            u: sp * a - cp * b,
                            v,
                            idx,
                        }),
                ),
                None => slabs.compact(
                    &mut filtered,
                    &turns,
                    neigh.iter().map(|&(d, idx)| FamilyPoint {
                        x: d.dot(&x),
                        u: d.dot(&y0),
                        v: d.dot(&z0),
                        idx,
                    }),
                ),
            };
            let filtered = &filtered[..kept];
            tried += zs.len();
            for z in zs {
                if !reachable(&z) {
                    local.reject(Rejection::Unreachable);
                    continue;
                }
                let (c, sn) = (z.dot(&z0), -z.dot(&y0));
                let mut kept = 0;
                for q in filtered {
                    let (yy, zz, inside) = slabs.turned(q, c, sn);
                    slab[kept] = SlabPoint {
                        x: q.x,
                        y: yy,
                        z: zz,
                        idx: q.idx,
                    };
                    kept += usize::from(inside);
                }
                match self.place(cfg, s, &slab[..kept], p, x, z, ray) {
                    Ok(mut c) => {
                        // a tilted or unlevel hand on a thin wall (see the module docs)
                        if (z.dot(&z0) < TILT_BASE_COS
                            || x.dot(&s.intent.up).abs() > THIN_LEVEL_SIN)
                            && c.grasp.width_m <= cfg.thin_tilt_width_m
                        {
                            c.quality -= cfg.thin_tilt_penalty;
                            c.grasp.score = c.quality;
                        }
                        out.push(c);
                    }
                    Err(r) => local.reject(r),
                }
            }
        }
        local.orientations = tried;
        tally.add(&local);
        out
    }

    /// Placement, deepening, filtering and scoring of one orientation.
    #[allow(clippy::too_many_arguments)]
    fn place(
        &self,
        cfg: &AntipodalConfig,
        s: &SampleCtx<'_>,
        slab: &[SlabPoint],
        p: Point3<f32>,
        x: Vector3<f32>,
        z: Vector3<f32>,
        ray: Vector3<f32>,
    ) -> Result<Candidate, Rejection> {
        let g = &cfg.gripper;
        let m = cfg.clearance_m;
        let (t, l) = (g.finger_thickness_m, g.finger_length_m);
        let n_work = self.work.len() as u32;
        let mut c = 0.0f32;
        let mut w = g.max_opening_m;
        let mut b = 0.0f32;
        let mut capped = false;
        let mut part_capped = false;
        let part_mode = self.proper_part;
        let fw = g.finger_width_m * 0.5;
        let y = z.cross(&x);
        let (hp, xn, yn, zn) = match &self.support {
            Some(sp) => (
                sp.height(&p),
                x.dot(&sp.normal),
                y.dot(&sp.normal),
                z.dot(&sp.normal),
            ),
            None => (0.0, 0.0, 0.0, 0.0),
        };
        // the deepest palm front of a hand centred at `c`, opened to
        // `2·half`, that keeps its fingertips' lowest corner `clearance`
        // above the support (a hand approaching it)
        let support_cap = |c: f32, half: f32| {
            self.support.as_ref().filter(|_| zn < -1e-3).map(|sp| {
                let half_x = half + t;
                let min_x = ((c - half_x) * xn).min((c + half_x) * xn);
                (hp + min_x - fw * yn.abs() - sp.clearance_m) / -zn - l
            })
        };
        // a hand opened wide may meet a neighbour (or, tilted, the support)
        // before it reaches a thin item: once, start again pre-shaped to the
        // target seen under the pads
        let mut restarted = false;
        let mut iter = 0;
        while iter < 3 {
            // deepest collision-free palm position
            let half = w * 0.5;
            // (branch-free: the loops below vectorise)
            let (col, inner) = (half + t + m, half - m);
            let lim = lanes_min(slab, |q| {
                let dx = (q.x - c).abs();
                let v = if dx >= inner { q.z - l - m } else { q.z - m };
                if dx <= col { v } else { f32::INFINITY }
            });
            b = lim - 1e-4;
            capped = false;
            if let Some(cap) = support_cap(c, half) {
                // the fingertips' lowest corner stays `clearance` above the plane
                let b_max = cap - 1e-4;
                if b_max < b {
                    b = b_max;
                    capped = true;
                }
            }
            // (the depth is checked once the hand has narrowed: a narrower
            // hand reaches deeper next to a support)
            if !b.is_finite() {
                return Err(Rejection::Blocked);
            }
            // a part asked for, and the rest of the object goes on between
            // the fingers beyond the part's deepest seen point: the pads
            // would meet that other part first, so the fingertips stop there
            part_capped = false;
            if part_mode {
                let gap = half - m;
                let under_pads = |q: &SlabPoint| {
                    q.idx < n_work && (q.x - c).abs() < gap && q.y.abs() <= fw && q.z <= b + l
                };
                let zt = slab
                    .iter()
                    .filter(|q| under_pads(q) && (q.idx as usize) < self.n_target && q.z > b + m)
                    .fold(f32::NEG_INFINITY, |a, q| a.max(q.z));
                if zt.is_finite() {
                    let stop = zt + cfg.part_overrun_m;
                    let beyond = slab
                        .iter()
                        .filter(|q| under_pads(q) && q.z > stop && self.far[q.idx as usize])
                        .count();
                    // the other part seen past it, or, where nothing is
                    // seen there, either pad going on past it into what the
                    // camera could not see (the inside of a bowl behind its
                    // near rim), where the rest of the object may be
                    // (not where the part lies low on the support: its parts
                    // lie side by side there, what is seen under its top
                    // edge is its own side, which a mask eroded at the
                    // outline leaves off, and the space beside it that its
                    // top hides from a camera above is its shadow)
                    let low = self.support.is_some() && hp + c * xn + stop * zn < LOW_PART_M;
                    if stop - l < b
                        && !low
                        && (beyond >= PART_BEYOND_POINTS
                            || self.free.as_ref().is_some_and(|fs| {
                                [-1.0f32, 1.0].into_iter().any(|sx| {
                                    let pad = p + x * (c + sx * (half - 2.0 * m));
                                    pad_hidden(fs, &pad, &y, &z, fw, stop, b + l)
                                })
                            }))
                    {
                        b = stop - l;
                        part_capped = true;
                        capped = false;
                    }
                }
            }
            // content extent (two passes, each vectorised: one pass keeping
            // both minima did not vectorise and was slower)
            let inside = |q: &SlabPoint| {
                (q.idx < n_work) & ((q.x - c).abs() < half - m) & (q.z > b + m) & (q.z <= b + l)
            };
            let lo = lanes_min(slab, |q| if inside(q) { q.x } else { f32::INFINITY });
            let hi = -lanes_min(slab, |q| if inside(q) { -q.x } else { f32::INFINITY });
            if !lo.is_finite() && iter == 0 && !restarted {
                restarted = true;
                // pre-shaped to the run of target points under the pads
                // around the sample, split where a finger fits between two
                // (a pinch across one side of a loop: a scissors' finger
                // hole, a mug's handle)
                let xs: Vec<f32> = slab
                    .iter()
                    .filter(|q| {
                        (q.idx as usize) < self.n_target
                            && q.y.abs() <= fw
                            && (q.x - c).abs() < half - m
                            && q.z <= l
                    })
                    .map(|q| q.x)
                    .collect();
                let (tlo, thi) = run_around(&xs, 0.0, t + 2.0 * m);
                let w0 = (thi - tlo + 2.0 * cfg.width_margin_m).min(g.max_opening_m);
                if tlo.is_finite() && w0 < w - 1e-3 {
                    c = 0.5 * (tlo + thi);
                    w = w0;
                    continue;
                }
            }
            if !lo.is_finite() {
                return Err(Rejection::Empty);
            }
            if iter == 2 {
                break;
            }
            // open by width_margin_m beyond the content on each side, as far
            // as the gripper opens (the clearance is kept either way)
            if hi - lo + 2.0 * m + 2e-4 > g.max_opening_m {
                return Err(Rejection::TooWide);
            }
            // (which jaws are seen is not known yet)
            let nw = (hi - lo + 2.0 * side_margin(cfg, capped, true)).min(g.max_opening_m);
            let nc = (lo + hi) * 0.5;
            if nc == c && nw == w {
                // settled: another pass would find the same depth and content
                break;
            }
            c = nc;
            w = nw;
            iter += 1;
        }
        // final content at (c, w, b)
        let half = w * 0.5;
        let (mut cnt, mut tcnt) = (0usize, 0usize);
        let (mut zmin, mut xsum) = (f32::INFINITY, 0.0f32);
        // the pads' first touch: the content's extremes within the pad footprint
        let (mut plo, mut phi) = (f32::INFINITY, f32::NEG_INFINITY);
        let (mut plo_z, mut phi_z) = (0.0f32, 0.0f32);
        let in_content = |q: &SlabPoint| {
            q.idx < n_work && (q.x - c).abs() < half - m && q.z > b + m && q.z <= b + l
        };
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for q in slab.iter().filter(|q| in_content(q)) {
            cnt += 1;
            tcnt += usize::from(!self.far[q.idx as usize]);
            zmin = zmin.min(q.z);
            xsum += q.x;
            lo = lo.min(q.x);
            hi = hi.max(q.x);
            if q.y.abs() <= fw {
                if q.x < plo {
                    plo = q.x;
                    plo_z = q.z;
                }
                if q.x > phi {
                    phi = q.x;
                    phi_z = q.z;
                }
            }
        }
        // content reaching a finger goes on past it: that finger would
        // close on nothing or run into the item (a pinch across an edge)
        let slack = m + EDGE_SLACK_M;
        if cnt < cfg.min_points {
            return Err(Rejection::TooFewPoints);
        }
        if !plo.is_finite() {
            return Err(Rejection::Empty);
        }
        if (tcnt as f32) < cfg.min_target_fraction * cnt as f32 {
            return Err(Rejection::OffTarget);
        }
        if lo < c - half + slack || hi > c + half - slack {
            return Err(Rejection::EdgePinch);
        }
        let tip = b + l;
        let mut depth = tip - zmin;
        let need = if capped {
            cfg.min_support_depth_m
        } else if part_capped {
            cfg.min_part_depth_m
        } else {
            cfg.min_depth_m
        };
        if depth < need {
            return Err(Rejection::TooShallow);
        }
        if let Some(sp) = &self.support
            && zn >= -1e-3
        {
            // approach level or rising: the swept palm's back is lowest
            let half_x = half + t;
            let min_x = ((c - half_x) * xn).min((c + half_x) * xn);
            let z_back = b - g.palm_depth_m - cfg.approach_sweep_m;
            let low = hp + min_x - fw * yn.abs() + (z_back * zn).min((b + l) * zn);
            if low < sp.clearance_m {
                return Err(Rejection::TouchesSupport);
            }
        }
        // contact patches, the way a closing pad meets the surface: at each
        // jaw the footprint content within `contact_band_m` of its extreme
        let band = cfg.contact_band_m;
        let mut jaws = [JawPatch::default(), JawPatch::default()];
        // the camera sees one side of the item: the normals next to a jaw's
        // contact lean toward the palm while the contact itself (the extreme,
        // often just past the silhouette) is level with the closing axis;
        // that lean (along the approach) is left out of the contact normals,
        // unless the extreme is at the fingertips (the item still widens
        // there: the pad's edge meets it, at that lean)
        let level = [plo_z < tip - LEVEL_TIP_M, phi_z < tip - LEVEL_TIP_M];
        for q in slab.iter().filter(|q| {
            (q.x - plo <= band || phi - q.x <= band) && q.y.abs() <= fw && in_content(q)
        }) {
            let raw = self.normals[q.idx as usize];
            let tgt = !self.far[q.idx as usize];
            let side = raw.dot(&z).abs() < SIDE_COS;
            let along = raw.dot(&x);
            for (k, jaw) in jaws.iter_mut().enumerate() {
                let (reach, out) = if k == 0 {
                    (q.x - plo, -along)
                } else {
                    (phi - q.x, along)
                };
                if reach <= band {
                    let nn = if level[k] { raw - z * raw.dot(&z) } else { raw };
                    jaw.add(q, &nn, out, tgt, side);
                }
            }
        }
        // both jaws on the target part, neither behind the visible surface
        // (every normal facing the other jaw: that finger would be inside)
        if jaws
            .iter()
            .any(|j| (j.target as f32) < cfg.min_target_fraction * j.n as f32)
        {
            return Err(Rejection::OffTarget);
        }
        if jaws.iter().any(|j| j.best_out < -cfg.max_inner_cos) {
            return Err(Rejection::NoContact);
        }
        // a round item goes on past what the camera saw where a jaw's best
        // normal is still turned away from the jaw by θ: on a section of
        // radius r, the seen extreme is r·cos θ from the centre, so
        // r = seen extent / (cos θ_l + cos θ_r) and the item goes on by
        // r·(1 − cos θ). (Normals all turned further than 70° are a box's
        // edge: its hidden face drops straight down, cos θ counts as 1.)
        // The hand is opened and re-centred for it, and the new finger
        // columns must still be free.
        let cos_of = |j: &JawPatch| {
            if j.best_out > ROUND_COS {
                j.best_out.min(1.0)
            } else {
                1.0
            }
        };
        let r_est = (phi - plo) / (cos_of(&jaws[0]) + cos_of(&jaws[1]));
        let hidden = |j: &JawPatch| {
            let h = r_est * (1.0 - cos_of(j));
            if j.observed() {
                h
            } else {
                h.max(UNSEEN_MARGIN_M)
            }
        };
        let (lo_h, hi_h) = (plo - hidden(&jaws[0]), phi + hidden(&jaws[1]));
        if hi_h - lo_h + 2.0 * m > g.max_opening_m {
            return Err(Rejection::TooWide);
        }
        let margin = |j: &JawPatch| side_margin(cfg, capped, j.observed());
        let (lo_m, hi_m) = (lo_h - margin(&jaws[0]), hi_h + margin(&jaws[1]));
        let w_h = (hi_m - lo_m).min(g.max_opening_m).max(w);
        let c_h = 0.5 * (lo_m + hi_m);
        if (c_h - c).abs() > 1e-4 || w_h > w + 1e-4 {
            let half_h = 0.5 * w_h;
            if let Some(cap) = support_cap(c_h, half_h)
                && cap < b
            {
                // a hand already stopped by the support stops a little
                // higher (as the deepening caps it), as deep as it still
                // may go; any other one would meet the support
                let raised = cap - 1e-4;
                if !capped || raised + l - zmin < need {
                    return Err(Rejection::TouchesSupport);
                }
                depth -= b - raised;
                b = raised;
            }
            let blocked = slab.iter().any(|q| {
                let dx = (q.x - c_h).abs();
                dx <= half_h + t + m && (q.z - m < b || (dx >= half_h - m && q.z - l - m < b))
            });
            if blocked {
                return Err(Rejection::HiddenSideBlocked);
            }
            c = c_h;
            w = w_h;
        }
        let half = w * 0.5;
        // the contact line between the two patches (an unobserved jaw, all
        // its contacts facing the palm, is put level with the other one)
        let pl = jaws[0].point(plo);
        let pr = jaws[1].point(phi);
        let (pl, pr) = match (jaws[0].observed(), jaws[1].observed()) {
            (true, false) => (pl, Vector3::new(pr.x, pl.y, pl.z)),
            (false, true) => (Vector3::new(pl.x, pr.y, pr.z), pr),
            _ => (pl, pr),
        };
        let d = pr - pl;
        let line = (x * d.x + y * d.y + z * d.z)
            .try_normalize(1e-6)
            .unwrap_or(x);
        let q_of = friction_score(cfg);
        // a patch across an edge or corner (normals of two faces) is no
        // contact to rely on: the pad would sit on the edge
        let (r0, r1) = CORNER_AGREEMENT;
        // and so is one that covers a sliver of the pad (a corner met by a
        // pad turned across it): a face or a rod across the pad fills it
        let (s0, s1) = PAD_COVER;
        let q_jaw = |j: &JawPatch, sign: f32| match j.normal() {
            Some(nrm) => {
                let cover = (j.y_hi - j.y_lo) / (2.0 * fw);
                q_of(sign * nrm.dot(&line))
                    * ((j.agreement() - r0) / (r1 - r0)).clamp(0.0, 1.0)
                    * ((cover - s0) / (s1 - s0)).clamp(0.0, 1.0)
            }
            None => 0.0,
        };
        let (ql, qr) = (q_jaw(&jaws[0], -1.0), q_jaw(&jaws[1], 1.0));
        // an unseen jaw (the far side) gets part of the seen one's quality:
        // most items are symmetric about the closing plane, not all
        // (none where the unseen jaw's normals turn toward the other jaw:
        // that is the edge of what was seen of a round item, which goes on
        // under the finger)
        // (and none for a jaw whose side-facing contacts are all turned
        // away from it: a face seen running along the closing axis, on
        // which the pad would slide)
        // an unseen jaw whose contacts are the deep end of what lies between
        // the fingers faces a surface the hand meets head-on, running along
        // the closing axis: nothing is there for that pad to close on (a
        // hidden face lies beyond an edge seen near the first contact)
        let deep = |j: &JawPatch| j.sum.z / j.n.max(1) as f32 - zmin > 0.5 * depth;
        if jaws
            .iter()
            .any(|j| !j.observed() && j.n_side < 2 && deep(j))
        {
            return Err(Rejection::NoContact);
        }
        let credit = |j: &JawPatch| {
            cfg.unseen_credit
                * ((j.best_out - UNSEEN_TURN.0) / (UNSEEN_TURN.1 - UNSEEN_TURN.0)).clamp(0.0, 1.0)
        };
        // neither jaw seen (a low box's sides, the camera above): nothing
        // says the contacts are good or bad; the edges seen near both
        // first contacts get half the credit of one unseen jaw
        let blind = |j: &JawPatch| if j.n_side >= 2 { 0.0 } else { credit(j) };
        let antipodal = match (jaws[0].observed(), jaws[1].observed()) {
            (true, false) => 0.5 * ql * (1.0 + credit(&jaws[1])),
            (false, true) => 0.5 * qr * (1.0 + credit(&jaws[0])),
            (false, false) => 0.5 * blind(&jaws[0]).min(blind(&jaws[1])),
            (true, true) => 0.5 * (ql + qr),
        };
        if antipodal < cfg.min_antipodal {
            return Err(Rejection::WouldSlip);
        }
        let centring = (1.0 - ((xsum / cnt as f32) - c).abs() / half.max(1e-6)).clamp(0.0, 1.0);
        let support = 0.5 * (cnt as f32 / (3.0 * cfg.min_points as f32)).min(1.0)
            + 0.5 * (depth / (l - m)).min(1.0);
        let gs = cfg.gravity_share;
        let approach =
            gs * (1.0 - z.dot(&s.intent.up)) * 0.5 + (1.0 - gs) * (1.0 + z.dot(&ray)) * 0.5;
        let wts = cfg.weights;
        let center = p + x * c + z * zmin;
        let mut grasp = Grasp::from_axes(center, z, x, w, depth, g.finger_width_m)
            .map_err(|_| Rejection::Degenerate)?;
        // a finger mostly behind what the camera saw is in the item, or in
        // whatever the item hides
        if let Some(fs) = &self.free
            && finger_occluded(fs, &grasp, g, cfg.occluder_depth_m, cfg.max_finger_occluded)
        {
            return Err(Rejection::FingerOccluded);
        }
        // an unseen jaw at a box's edge (every normal turned more than 70°
        // from it), the hand closing level: the pad pushes on the hidden,
        // vertical face under the edge, at the angle `hidden_faces` finds
        // (last, as the dearest test: a pass over the slab)
        let edge_like = |j: &JawPatch| !j.observed() && j.best_out <= ROUND_COS;
        let need = [edge_like(&jaws[0]), edge_like(&jaws[1])];
        let up_h = Vector3::new(
            s.intent.up.dot(&x),
            s.intent.up.dot(&y),
            s.intent.up.dot(&z),
        );
        let antipodal = if (need[0] || need[1]) && up_h.x.abs() <= 0.5 {
            let content = Content {
                c,
                half,
                b,
                m,
                l,
                fw,
                n_work,
            };
            let ext = [plo, phi];
            antipodal
                * hidden_faces(
                    slab,
                    &self.normals,
                    &content,
                    need,
                    ext,
                    band,
                    &up_h,
                    s.intent.up,
                    &q_of,
                )
        } else {
            antipodal
        };
        if antipodal < cfg.min_antipodal {
            return Err(Rejection::WouldSlip);
        }
        // the visibility term is 1 here (an upper bound); the best
        // candidates get theirs once all are ranked (`detect_grasps`)
        let visibility = 1.0;
        let quality = (wts.antipodal * antipodal
            + wts.centring * centring
            + wts.support * support
            + wts.approach * approach
            + wts.visibility * visibility)
            / (wts.antipodal + wts.centring + wts.support + wts.approach + wts.visibility);
        grasp.score = quality;
        Ok(Candidate { grasp, quality })
    }
}

/// The score of a contact whose normal makes a cosine `cos` with the
/// contact line: 1 up to `atan μ − friction_margin_deg`, falling linearly to
/// 0 at `atan μ + friction_falloff_deg`.
/// The opening past the content on one side (step 4):
/// `support_width_margin_m` for a hand stopped by the support on a side
/// whose jaw the camera saw, `width_margin_m` otherwise.
fn side_margin(cfg: &AntipodalConfig, capped: bool, seen: bool) -> f32 {
    if capped && seen {
        cfg.support_width_margin_m
    } else {
        cfg.width_margin_m
    }
}

fn friction_score(cfg: &AntipodalConfig) -> impl Fn(f32) -> f32 + use<> {
    let fric = cfg.friction_coef.atan();
    let full = (fric - cfg.friction_margin_deg.to_radians()).max(0.0);
    let zero_at = fric + cfg.friction_falloff_deg.to_radians();
    move |cos: f32| {
        let ang = cos.clamp(-1.0, 1.0).acos();
        (1.0 - (ang - full) / (zero_at - full).max(1e-3)).clamp(0.0, 1.0)
    }
}

/// The hand at the final placement, for a pass over the content.
struct Content {
    c: f32,
    half: f32,
    b: f32,
    m: f32,
    l: f32,
    fw: f32,
    n_work: u32,
}

/// How well the pads would push on the hidden faces under the box edges met
/// by the unseen jaws `need` (0 for a pinch across a corner, 1 square on, or
/// where nothing says), the hand closing level: the hidden face under an
/// edge stands on the support, so it is vertical and holds the edge line;
/// its normal, level and square to the edge, meets the closing axis at the
/// angle the pad would push on it, scored by `q_of` (a pinch across a
/// corner pushes on two faces at 45° or more, and slips). Only a flat, level
/// top seen up to the edge counts (the normals of the jaw's band, within
/// `band` of its extreme `ext`, agree and face `up`: a round bar's turn
/// across it). The edge is the line fitted (least squares, `x` and `z` on
/// `y`) through the content's outermost point in each of `EDGE_BINS` strips
/// across the pad. `up_h` is `up` in the hand frame.
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn hidden_faces(
    slab: &[SlabPoint],
    normals: &[Vector3<f32>],
    h: &Content,
    need: [bool; 2],
    ext: [f32; 2],
    band: f32,
    up_h: &Vector3<f32>,
    up: Vector3<f32>,
    q_of: &dyn Fn(f32) -> f32,
) -> f32 {
    let mut outline: [[Option<Point3<f32>>; EDGE_BINS]; 2] = [[None; EDGE_BINS]; 2];
    let mut top = [Vector3::zeros(); 2];
    let mut n_band = [0usize; 2];
    let between = |q: &&SlabPoint| {
        q.idx < h.n_work
            && q.y.abs() <= h.fw
            && (q.x - h.c).abs() < h.half - h.m
            && q.z > h.b + h.m
            && q.z <= h.b + h.l
    };
    for q in slab.iter().filter(between) {
        let bin = (((q.y + h.fw) / (2.0 * h.fw)) * EDGE_BINS as f32).floor();
        let bin = (bin.max(0.0) as usize).min(EDGE_BINS - 1);
        for k in 0..2 {
            if !need[k] {
                continue;
            }
            let sign = if k == 0 { -1.0f32 } else { 1.0 };
            if sign * (ext[k] - q.x) <= band
                && let Some(u) = normals[q.idx as usize].try_normalize(1e-6)
            {
                top[k] += u;
                n_band[k] += 1;
            }
            let slot = &mut outline[k][bin];
            if slot.is_none_or(|o| sign * q.x > sign * o.x) {
                *slot = Some(Point3::new(q.x, q.y, q.z));
            }
        }
    }
    let face = |k: usize| {
        let top = top[k] / n_band[k].max(1) as f32;
        if !need[k] || top.norm() < EDGE_TOP.0 || top.normalize().dot(&up) < EDGE_TOP.1 {
            return 1.0;
        }
        // the edge line: x and z fitted on y (least squares) over the
        // strips' outermost points, spread at least `EDGE_MIN_LENGTH_M`
        let (mut n, mut sy, mut sx, mut sz, mut syy, mut sxy, mut szy) =
            (0.0f32, 0.0f32, 0.0f32, 0.0f32, 0.0f32, 0.0f32, 0.0f32);
        let (mut ylo, mut yhi) = (f32::INFINITY, f32::NEG_INFINITY);
        for p in outline[k].iter().flatten() {
            n += 1.0;
            sy += p.y;
            sx += p.x;
            sz += p.z;
            syy += p.y * p.y;
            sxy += p.x * p.y;
            szy += p.z * p.y;
            ylo = ylo.min(p.y);
            yhi = yhi.max(p.y);
        }
        let var = syy - sy * sy / n.max(1.0);
        if n < 3.0 || yhi - ylo < EDGE_MIN_LENGTH_M || var <= 0.0 {
            return 1.0;
        }
        let slope_x = (sxy - sx * sy / n) / var;
        let slope_z = (szy - sz * sy / n) / var;
        let d = Vector3::new(slope_x, 1.0, slope_z).normalize();
        match d.cross(up_h).try_normalize(1e-6) {
            Some(nf) if d.dot(up_h).abs() <= 0.5 => q_of(nf.x.abs()),
            _ => 1.0,
        }
    };
    face(0).min(face(1))
}

/// The bounding box of `points` widened by `by` on every side.
fn widened(points: &[Point3<f32>], by: f32) -> (Vector3<f32>, Vector3<f32>) {
    let mut lo = Vector3::repeat(f32::INFINITY);
    let mut hi = Vector3::repeat(f32::NEG_INFINITY);
    for p in points {
        lo = lo.inf(&p.coords);
        hi = hi.sup(&p.coords);
    }
    (lo.add_scalar(-by), hi.add_scalar(by))
}

/// The hand's reach from a sample: along the closing axis and across the
/// fingers (each with the clearance), and the radius of the ball that
/// holds the hand's slab up to the fingertips, metres.
fn hand_reach(cfg: &AntipodalConfig) -> (f32, f32, f32) {
    let g = &cfg.gripper;
    let m = cfg.clearance_m;
    let margin = cfg.width_margin_m.max(cfg.support_width_margin_m);
    let reach_x = g.max_opening_m * 0.5 + margin + g.finger_thickness_m + m;
    let reach_y = g.finger_width_m * 0.5 + m;
    let reach_z = g.finger_length_m;
    let r_near = (reach_x * reach_x + reach_y * reach_y + reach_z * reach_z).sqrt();
    (reach_x, reach_y, r_near)
}

/// The least of `f` over `slab` (`∞` when empty), in eight independent
/// lanes (the minimum does not depend on the order; one running minimum
/// would chain every step on the last).
#[inline(always)]
fn lanes_min(slab: &[SlabPoint], f: impl Fn(&SlabPoint) -> f32) -> f32 {
    const L: usize = 8;
    let mut acc = [f32::INFINITY; L];
    let chunks = slab.chunks_exact(L);
    let rest = chunks.remainder();
    for ch in chunks {
        for (a, q) in acc.iter_mut().zip(ch) {
            *a = a.min(f(q));
        }
    }
    for (a, q) in acc.iter_mut().zip(rest) {
        *a = a.min(f(q));
    }
    acc.into_iter().fold(f32::INFINITY, f32::min)
}

/// Whether most of a pad past a part lies behind what the camera saw: of
/// [`PAD_SAMPLES`] × [`PAD_SAMPLES`] points across the pad (`y` within
/// `±half_width`, through `pad`, the pad's line at the grasp's origin) and
/// along it from `from_z` to `to_z` (exclusive, inclusive) along `z`.
fn pad_hidden(
    fs: &FreeSpace,
    pad: &Point3<f32>,
    y: &Vector3<f32>,
    z: &Vector3<f32>,
    half_width: f32,
    from_z: f32,
    to_z: f32,
) -> bool {
    let mut hidden = 0usize;
    for i in 0..PAD_SAMPLES {
        let yy = half_width * (2.0 * i as f32 / (PAD_SAMPLES - 1) as f32 - 1.0);
        for k in 1..=PAD_SAMPLES {
            let zz = from_z + (to_z - from_z) * k as f32 / PAD_SAMPLES as f32;
            let q = pad + y * yy + z * zz;
            hidden += usize::from(fs.seen(&q) == crate::freespace::Seen::Occluded);
        }
    }
    2 * hidden > PAD_SAMPLES * PAD_SAMPLES
}

/// Samples across and along a pad for [`pad_hidden`].
const PAD_SAMPLES: usize = 3;

/// The content of one jaw's contact band.
#[derive(Default)]
struct JawPatch {
    /// Points in the band, and those on the target.
    n: usize,
    target: usize,
    /// Sum of their hand-frame positions.
    sum: Vector3<f32>,
    /// Side-facing points (normal not toward the palm): count, positions, normals.
    n_side: usize,
    sum_side: Vector3<f32>,
    normal_side: Vector3<f32>,
    /// Largest cosine between a normal and the jaw's outward direction,
    /// over all points and over the side-facing ones.
    best_out: f32,
    best_side_out: f32,
    /// Extent of the side-facing contacts across the pad (hand-frame `y`).
    y_lo: f32,
    y_hi: f32,
}

impl JawPatch {
    fn add(&mut self, q: &SlabPoint, normal: &Vector3<f32>, out: f32, target: bool, side: bool) {
        if self.n == 0 {
            self.best_out = -1.0;
            self.best_side_out = -1.0;
        }
        self.n += 1;
        self.target += usize::from(target);
        let v = Vector3::new(q.x, q.y, q.z);
        self.sum += v;
        self.best_out = self.best_out.max(out);
        if side && let Some(u) = normal.try_normalize(1e-6) {
            self.best_side_out = self.best_side_out.max(out);
            if self.n_side == 0 {
                self.y_lo = q.y;
                self.y_hi = q.y;
            }
            self.y_lo = self.y_lo.min(q.y);
            self.y_hi = self.y_hi.max(q.y);
            self.n_side += 1;
            self.sum_side += v;
            self.normal_side += u;
        }
    }
    /// Whether the jaw's contact is seen (side-facing normals in its band).
    fn observed(&self) -> bool {
        self.n_side >= 2 && self.best_side_out >= SEEN_COS
    }
    /// The contact point (hand frame): the side-facing points' centroid when
    /// observed, else the band's centroid, at the extreme `x_ext`.
    fn point(&self, x_ext: f32) -> Vector3<f32> {
        let mut p = if self.observed() {
            self.sum_side / self.n_side as f32
        } else {
            self.sum / self.n.max(1) as f32
        };
        p.x = 0.5 * (p.x + x_ext);
        p
    }
    /// The mean outward normal of the side-facing contacts (world frame).
    fn normal(&self) -> Option<Vector3<f32>> {
        if self.observed() {
            self.normal_side.try_normalize(1e-6)
        } else {
            None
        }
    }
    /// How much the side-facing normals agree: the mean resultant length
    /// (1 on a face, about 0.7 on a corner half on each face).
    fn agreement(&self) -> f32 {
        self.normal_side.norm() / self.n_side.max(1) as f32
    }
}

/// A jaw's contact is seen when some side-facing normal in its band is
/// within 45° of the jaw's outward direction (else only the surface's
/// approach to a hidden extreme is seen).
const SEEN_COS: f32 = std::f32::consts::FRAC_1_SQRT_2;

/// The content must end at least this much (beyond the clearance) inside
/// each finger, metres.
const EDGE_SLACK_M: f32 = 0.0005;

/// An unseen jaw whose best normal has a cosine with its outward direction
/// below the first value gets no credit, above the second full credit.
const UNSEEN_TURN: (f32, f32) = (-0.1, 0.1);

/// Contact normals turned further than this (cosine) from a jaw are
/// taken for the flank of an edge, not of a round surface (70°).
const ROUND_COS: f32 = 0.34;

/// Shortest run across the pad of an unseen jaw's band that gives its edge
/// line, and the strips across the pad that trace it.
const EDGE_MIN_LENGTH_M: f32 = 0.008;
const EDGE_BINS: usize = 5;

/// Least agreement of an edge band's normals (mean resultant length: about
/// 11° of spread), and least cosine of their mean with `up` (14°), for a
/// flat, level top seen up to a box's edge (a round bar's normals turn
/// across the band: a mug's handle seen from above gave 0.95–0.98 and
/// 0.91–0.93, a hammer's head 0.99 and 0.99–1).
const EDGE_TOP: (f32, f32) = (0.98, 0.97);

/// Share of the pad's width a contact patch spans below which it is a
/// corner (score 0), and above which a face or rod (score 1).
const PAD_COVER: (f32, f32) = (0.25, 0.55);

/// Mean resultant length of a contact patch's normals below which it is an
/// edge (score 0), and above which a face (score 1).
const CORNER_AGREEMENT: (f32, f32) = (0.75, 0.93);

/// Contacts whose normal makes a cosine above this with the approach axis
/// face the palm, not a jaw, and do not count for the antipodal term.
const SIDE_COS: f32 = 0.85;

struct SampleCtx<'a> {
    cfg: &'a AntipodalConfig,
    intent: &'a GraspIntent,
    r_near2: f32,
    reach_x: f32,
    reach_y: f32,
    /// `(cos, sin, prunable)` of each tilt: of a prunable ±θ pair only the
    /// one toward the camera is tried.
    tilts: Vec<(f32, f32, bool)>,
}

/// `k` (< `points.len()`) indices spread over `points`: a cubic grid's
/// cell edge is searched until between `k` and `1.25·k` cells are occupied
/// (from the surface estimate `e = v·√(n/k)` for `n` points `v` apart,
/// corrected by `√(cells/k)`, a surface's cell count going as `1/e²`); `k`
/// of those cells are drawn, and one point of each. Samples so spread
/// cover the target evenly where plain random draws bunch up, so fewer of
/// them do. Sorted.
fn spread_samples(
    points: &[Point3<f32>],
    k: usize,
    spacing_m: f32,
    rng: &mut ChaCha8Rng,
) -> Vec<usize> {
    let mut lo = Vector3::repeat(f32::INFINITY);
    for p in points {
        lo = lo.inf(&p.coords);
    }
    // (cell key, point) sorted by key
    let cells_of = |edge: f32| {
        let mut keys: Vec<(u64, u32)> = points
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let c = [0, 1, 2].map(|a| (((p.coords[a] - lo[a]) / edge) as u64).min(0x1f_ffff));
                ((c[0] << 42) | (c[1] << 21) | c[2], i as u32)
            })
            .collect();
        keys.sort_unstable();
        let n = keys.windows(2).filter(|w| w[0].0 != w[1].0).count() + 1;
        (keys, n)
    };
    let mut edge = spacing_m.max(1e-4) * (points.len() as f32 / k as f32).sqrt();
    let (mut keys, mut n) = cells_of(edge);
    let mut best: Option<(Vec<(u64, u32)>, usize)> = None;
    for _ in 0..8 {
        if n >= k {
            let done = n * 4 <= k * 5;
            best = Some((keys, n));
            if done {
                break;
            }
        }
        // aim a little above k
        edge *= (n as f32 / (1.1 * k as f32)).sqrt().clamp(0.5, 2.0);
        (keys, n) = cells_of(edge);
    }
    let (keys, _) = best.unwrap_or_else(|| cells_of(1e-6));
    // runs of equal keys are the cells
    let mut cells: Vec<&[(u64, u32)]> = keys.chunk_by(|a, b| a.0 == b.0).collect();
    if cells.len() > k {
        let keep = sample(rng, cells.len(), k).into_vec();
        cells = keep.into_iter().map(|c| cells[c]).collect();
    }
    let mut picks: Vec<usize> = cells
        .iter()
        .map(|c| c[rng.random_range(0..c.len())].1 as usize)
        .collect();
    picks.sort_unstable();
    picks.dedup();
    picks
}

/// Which points are the support itself: low (below the band) and in a
/// neighbourhood that is low too (median height within `2·voxel` under
/// half the band), so a thin part lying on the support (a blade, a lid)
/// stays an obstacle even where depth noise pushes single points down.
fn support_points(s: &Support, points: &[Point3<f32>], voxel_m: f32) -> Vec<bool> {
    let r = 2.0 * voxel_m;
    let all = (Vector3::repeat(f32::MIN), Vector3::repeat(f32::MAX));
    let grid = NearGrid::new(points, |_| true, all, r);
    let mut near = Vec::new();
    let mut hs: Vec<f32> = Vec::new();
    points
        .iter()
        .map(|p| {
            if !s.is_support(p) {
                return false;
            }
            near.clear();
            grid.within(p, r * r, &mut near);
            hs.clear();
            hs.extend(near.iter().map(|&(_, i)| s.height(&points[i as usize])));
            if hs.len() < 3 {
                return true;
            }
            let mid = hs.len() / 2;
            let (_, med, _) = hs.select_nth_unstable_by(mid, f32::total_cmp);
            *med < 0.5 * s.band_m
        })
        .collect()
}

/// The run of values around `x0` with no gap of `gap` or more between
/// neighbours in sorted order: `(lo, hi)`, empty (`lo > hi`) when `xs` is.
/// The least value at or above `x0` (else the greatest) seeds the run.
///
/// No sort: the values fall in cells `gap` wide, two values in one cell
/// are less than `gap` apart and an empty cell is a gap, so a run is a
/// chain of neighbouring cells, each joined to the next when the next
/// one's least value is less than `gap` above its greatest.
fn run_around(xs: &[f32], x0: f32, gap: f32) -> (f32, f32) {
    const CELLS: usize = 64;
    let (mut lo, mut hi, mut seed) = (f32::INFINITY, f32::NEG_INFINITY, f32::INFINITY);
    for &v in xs {
        lo = lo.min(v);
        hi = hi.max(v);
        if v >= x0 {
            seed = seed.min(v);
        }
    }
    if xs.is_empty() {
        return (f32::INFINITY, f32::NEG_INFINITY);
    }
    if !seed.is_finite() {
        seed = hi;
    }
    let span = (hi - lo) / gap;
    if span.is_nan() || span >= (CELLS - 1) as f32 {
        // too many cells (or no finite gap)
        return run_by_sorting(xs, x0, gap);
    }
    let cell = |v: f32| (((v - lo) / gap) as usize).min(CELLS - 1);
    let mut cells = [(f32::INFINITY, f32::NEG_INFINITY); CELLS];
    for &v in xs {
        let c = &mut cells[cell(v)];
        c.0 = c.0.min(v);
        c.1 = c.1.max(v);
    }
    let k = cell(seed);
    let (mut i, mut j) = (k, k);
    while i > 0 && cells[i].0 - cells[i - 1].1 < gap {
        i -= 1;
    }
    while j + 1 < CELLS && cells[j + 1].0 - cells[j].1 < gap {
        j += 1;
    }
    (cells[i].0, cells[j].1)
}

/// [`run_around`] by its definition: `xs` sorted, the least value at or
/// above `x0` (else the greatest), and its neighbours while they are less
/// than `gap` apart.
fn run_by_sorting(xs: &[f32], x0: f32, gap: f32) -> (f32, f32) {
    let mut s = xs.to_vec();
    s.sort_unstable_by(f32::total_cmp);
    let Some(last) = s.len().checked_sub(1) else {
        return (f32::INFINITY, f32::NEG_INFINITY);
    };
    let k = s.partition_point(|&v| v < x0).min(last);
    let (mut i, mut j) = (k, k);
    while i > 0 && s[i] - s[i - 1] < gap {
        i -= 1;
    }
    while j < last && s[j + 1] - s[j] < gap {
        j += 1;
    }
    (s[i], s[j])
}

/// The direction of largest spread of a point set (unit; `x` for fewer
/// than three points or no spread): the eigenvector of the largest
/// eigenvalue of the covariance `C` ([`langgrasp_pcl::normals::covariance`]),
/// found as the smallest one of `−C` in closed form
/// ([`langgrasp_pcl::normals::smallest_eigenvector`]; an iterative
/// decomposition here cost about 5 % of a detection).
fn principal_axis(points: impl Iterator<Item = Point3<f32>>) -> Vector3<f32> {
    langgrasp_pcl::normals::covariance(points.map(|p| [p.x, p.y, p.z]), &Point3::origin())
        .and_then(|c| langgrasp_pcl::normals::smallest_eigenvector(c.map(|v| -v)))
        .map(|v| Vector3::new(v.x as f32, v.y as f32, v.z as f32))
        .and_then(|v| v.try_normalize(1e-6))
        .unwrap_or(Vector3::x())
}

#[cfg(test)]
mod tests {
    use super::{
        AntipodalConfig, Content, FamilyPoint, SlabFilter, SlabPoint, friction_score, hidden_faces,
        lanes_min, run_around, run_by_sorting,
    };
    use nalgebra::Vector3;

    /// A box's flat top seen from above up to its edge under the right pad
    /// (hand frame: closing `x`, pad width `y`, approach `z` straight down):
    /// with the edge square to the closing axis the pad pushes square on the
    /// hidden face below it; across a corner (the edge running at 48° to the
    /// closing axis) it would push at 42° and slip; a top whose normals do
    /// not face up (a round bar) says nothing.
    #[test]
    fn a_pad_on_a_hidden_face_under_a_seen_edge() {
        let q_of = friction_score(&AntipodalConfig::default());
        let hand = Content {
            c: 0.0,
            half: 0.03,
            b: -0.02,
            m: 0.0015,
            l: 0.05,
            fw: 0.01,
            n_work: 10_000,
        };
        // the top face: x from −0.02 to the edge, on a 1 mm grid
        let top = |edge_x: &dyn Fn(f32) -> f32| -> Vec<SlabPoint> {
            let mut pts = Vec::new();
            for i in 0..=20 {
                let y = -0.01 + 0.001 * i as f32;
                for j in 0..60 {
                    let x = -0.02 + 0.001 * j as f32;
                    if x <= edge_x(y) {
                        let idx = pts.len() as u32;
                        pts.push(SlabPoint { x, y, z: 0.0, idx });
                    }
                }
            }
            pts
        };
        let (up, up_h) = (Vector3::z(), Vector3::new(0.0, 0.0, -1.0));
        let face = |slab: &[SlabPoint], normal: Vector3<f32>| {
            let normals = vec![normal; slab.len()];
            let phi = slab.iter().fold(f32::NEG_INFINITY, |a, q| a.max(q.x));
            let ext = [-0.02, phi];
            hidden_faces(
                slab,
                &normals,
                &hand,
                [false, true],
                ext,
                0.006,
                &up_h,
                up,
                &q_of,
            )
        };
        let square = top(&|_| 0.02);
        assert!((face(&square, up) - 1.0).abs() < 1e-6);
        let corner = top(&|y| 0.015 + 0.9 * y);
        assert_eq!(face(&corner, up), 0.0);
        let tilted = Vector3::new(0.5, 0.0, 0.866);
        assert_eq!(face(&corner, tilted), 1.0);
    }

    #[test]
    fn a_run_stops_at_a_gap_a_finger_fits_in() {
        // two sides of a loop, 3 cm apart, each 1 cm thick
        let xs = [-0.02, -0.015, -0.01, 0.02, 0.025, 0.03];
        assert_eq!(run_around(&xs, -0.012, 0.01), (-0.02, -0.01));
        assert_eq!(run_around(&xs, 0.021, 0.01), (0.02, 0.03));
        // past the last value: the last run
        assert_eq!(run_around(&xs, 0.5, 0.01), (0.02, 0.03));
        // a gap narrower than a finger joins them
        assert_eq!(run_around(&xs, 0.0, 0.04), (-0.02, 0.03));
        let (lo, hi) = run_around(&[], 0.0, 0.01);
        assert!(lo > hi);
        // unsorted input, the same runs
        let shuffled = [0.025, -0.01, 0.03, -0.02, 0.02, -0.015];
        assert_eq!(run_around(&shuffled, -0.012, 0.01), (-0.02, -0.01));
        assert_eq!(run_around(&shuffled, 0.5, 0.01), (0.02, 0.03));
    }

    /// The family's compaction keeps, in order, exactly the points that
    /// the closing-axis test and some approach's slab test keep, for none,
    /// one, two, three and more approaches.
    #[test]
    fn a_family_keeps_the_points_of_some_approach_slab() {
        let mut u = crate::test_uniform(5);
        let mut next = move || 0.2 * (u() - 0.5);
        let pts: Vec<FamilyPoint> = (0..500)
            .map(|i| FamilyPoint {
                x: next(),
                u: next(),
                v: next(),
                idx: i,
            })
            .collect();
        let f = SlabFilter {
            reach_x: 0.06,
            reach_y: 0.012,
            z_far: 0.05,
        };
        let turn = |deg: f32| (deg.to_radians().cos(), deg.to_radians().sin());
        let all = [turn(0.0), turn(30.0), turn(-30.0), turn(60.0)];
        for n in 0..=all.len() {
            let turns = &all[..n];
            let mut out = vec![FamilyPoint::default(); pts.len()];
            let kept = f.compact(&mut out, turns, pts.iter().copied());
            let got: Vec<u32> = out[..kept].iter().map(|q| q.idx).collect();
            let want: Vec<u32> = pts
                .iter()
                .filter(|q| {
                    q.x.abs() <= f.reach_x
                        && (n > 3
                            || turns.iter().any(|&(c, sn)| {
                                (c * q.u + sn * q.v).abs() <= f.reach_y
                                    && c * q.v - sn * q.u < f.z_far
                            }))
                        && n > 0
                })
                .map(|q| q.idx)
                .collect();
            assert_eq!(got, want, "{n} approaches");
            // a thin slab keeps few of a neighbourhood
            if (1..=3).contains(&n) {
                assert!(kept > 0 && kept < pts.len() / 2, "{n}: {kept}");
            }
        }
    }

    #[test]
    fn lane_minimum_is_the_minimum() {
        let mut u = crate::test_uniform(11);
        let mut next = move || u() - 0.5;
        // every length around the lane count, and empty
        for n in 0..40 {
            let slab: Vec<SlabPoint> = (0..n)
                .map(|i| SlabPoint {
                    x: next(),
                    y: next(),
                    z: next(),
                    idx: i as u32,
                })
                .collect();
            let f = |q: &SlabPoint| {
                if q.idx.is_multiple_of(3) {
                    f32::INFINITY
                } else {
                    q.x - q.z
                }
            };
            let want = slab.iter().map(f).fold(f32::INFINITY, f32::min);
            assert_eq!(lanes_min(&slab, f), want, "n = {n}");
        }
    }

    #[test]
    fn runs_found_by_cells_are_the_sorted_runs() {
        // the run as a connected set, without sorting or cells: from the
        // seed, take in any value less than `gap` beyond either end until
        // none is left
        let grown = |xs: &[f32], x0: f32, gap: f32| {
            let above = xs.iter().copied().filter(|&v| v >= x0).reduce(f32::min);
            let seed = above.unwrap_or_else(|| xs.iter().copied().fold(f32::MIN, f32::max));
            let (mut lo, mut hi) = (seed, seed);
            loop {
                let l = xs
                    .iter()
                    .copied()
                    .filter(|&v| v < lo && lo - v < gap)
                    .reduce(f32::min);
                let h = xs
                    .iter()
                    .copied()
                    .filter(|&v| v > hi && v - hi < gap)
                    .reduce(f32::max);
                if l.is_none() && h.is_none() {
                    return (lo, hi);
                }
                lo = l.unwrap_or(lo);
                hi = h.unwrap_or(hi);
            }
        };
        let mut next = crate::test_uniform(7);
        for trial in 0..2000 {
            let n = 1 + trial % 40;
            // clustered values over a hand's opening, and sometimes a range
            // of many more cells than the cell table holds
            let spread = if trial % 7 == 0 { 2.0 } else { 0.085 };
            let xs: Vec<f32> = (0..n)
                .map(|_| {
                    let c = (next() * 4.0).floor() * 0.25 - 0.5;
                    (c + next() * 0.3) * spread
                })
                .collect();
            let x0 = (next() - 0.5) * 0.1;
            let gap = 0.004 + next() * 0.02;
            let want = grown(&xs, x0, gap);
            assert_eq!(
                run_by_sorting(&xs, x0, gap),
                want,
                "{xs:?} x0 {x0} gap {gap}"
            );
            assert_eq!(run_around(&xs, x0, gap), want, "{xs:?} x0 {x0} gap {gap}");
        }
    }
}
