//! nalgebra (public API) <-> glam (parry) conversions, by copying floats.

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use parry3d::math::{Pose, Rot3, Vector};

#[inline]
pub(crate) fn pose(iso: &Isometry3<f32>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    Pose::from_parts(
        Vector::new(t.x, t.y, t.z),
        Rot3::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

#[inline]
pub(crate) fn iso(p: &Pose) -> Isometry3<f32> {
    let t = p.translation;
    let q = p.rotation;
    Isometry3::from_parts(
        Translation3::new(t.x, t.y, t.z),
        UnitQuaternion::new_normalize(Quaternion::new(q.w, q.x, q.y, q.z)),
    )
}

#[inline]
pub(crate) fn vec(v: &Vector3<f32>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

#[inline]
pub(crate) fn pt(p: &Point3<f32>) -> Vector {
    Vector::new(p.x, p.y, p.z)
}

#[inline]
pub(crate) fn na_vec(v: Vector) -> Vector3<f32> {
    Vector3::new(v.x, v.y, v.z)
}

#[inline]
pub(crate) fn na_pt(v: Vector) -> Point3<f32> {
    Point3::new(v.x, v.y, v.z)
}

/// Whether every number of an isometry is finite.
pub(crate) fn iso_is_finite(iso: &Isometry3<f32>) -> bool {
    iso.translation.vector.iter().all(|c| c.is_finite())
        && iso.rotation.coords.iter().all(|c| c.is_finite())
}
