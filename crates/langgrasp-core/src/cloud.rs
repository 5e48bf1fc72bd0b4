//! Point clouds in the camera frame.

use crate::error::{Error, Result};
use nalgebra::{Isometry3, Point3, Vector3};

/// A point cloud: xyz in metres, with optional per-point normals, colours and
/// the row-major index of the source pixel (`v · width + u`).
///
/// Every optional channel, when present, has one entry per point.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    /// Positions, metres.
    pub points: Vec<Point3<f32>>,
    /// Unit normals.
    pub normals: Option<Vec<Vector3<f32>>>,
    /// 8-bit RGB colours.
    pub colors: Option<Vec<[u8; 3]>>,
    /// Source pixel index of each point.
    pub pixels: Option<Vec<u32>>,
}

impl PointCloud {
    /// An empty cloud.
    pub fn new() -> Self {
        Self::default()
    }

    /// A cloud of bare positions.
    pub fn from_points(points: Vec<Point3<f32>>) -> Self {
        PointCloud {
            points,
            ..Default::default()
        }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether there are no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Checks that every channel has one entry per point and every
    /// coordinate is finite.
    pub fn validate(&self) -> Result<()> {
        let n = self.points.len();
        let check = |name: &str, len: Option<usize>| match len {
            Some(l) if l != n => Err(Error::invalid(
                "point cloud",
                format!("{name} has {l} entries for {n} points"),
            )),
            _ => Ok(()),
        };
        check("normals", self.normals.as_ref().map(Vec::len))?;
        check("colors", self.colors.as_ref().map(Vec::len))?;
        check("pixels", self.pixels.as_ref().map(Vec::len))?;
        if let Some(i) = self
            .points
            .iter()
            .position(|p| !p.coords.iter().all(|c| c.is_finite()))
        {
            return Err(Error::invalid(
                "point cloud",
                format!("point {i} is not finite"),
            ));
        }
        Ok(())
    }

    /// A new cloud with the points at `indices` (all channels kept).
    pub fn select(&self, indices: &[usize]) -> PointCloud {
        PointCloud {
            points: indices.iter().map(|&i| self.points[i]).collect(),
            normals: self
                .normals
                .as_ref()
                .map(|n| indices.iter().map(|&i| n[i]).collect()),
            colors: self
                .colors
                .as_ref()
                .map(|c| indices.iter().map(|&i| c[i]).collect()),
            pixels: self
                .pixels
                .as_ref()
                .map(|p| indices.iter().map(|&i| p[i]).collect()),
        }
    }

    /// Applies a rigid transform to positions and normals.
    pub fn transform(&mut self, iso: &Isometry3<f32>) {
        for p in &mut self.points {
            *p = iso * *p;
        }
        if let Some(ns) = &mut self.normals {
            for n in ns {
                *n = iso.rotation * *n;
            }
        }
    }

    /// The axis-aligned bounds `(min, max)`, `None` for an empty cloud.
    pub fn bounds(&self) -> Option<(Point3<f32>, Point3<f32>)> {
        let first = *self.points.first()?;
        Some(
            self.points
                .iter()
                .fold((first, first), |(lo, hi), p| (lo.inf(p), hi.sup(p))),
        )
    }

    /// The mean position, `None` for an empty cloud.
    pub fn centroid(&self) -> Option<Point3<f32>> {
        if self.points.is_empty() {
            return None;
        }
        let sum = self
            .points
            .iter()
            .fold(Vector3::zeros(), |s, p| s + p.coords);
        Some(Point3::from(sum / self.points.len() as f32))
    }

    /// Appends another cloud; channels present in only one side are dropped.
    pub fn extend(&mut self, other: &PointCloud) {
        let was_empty = self.points.is_empty();
        fn merge<T: Clone>(a: &mut Option<Vec<T>>, b: &Option<Vec<T>>, was_empty: bool) {
            match (a.as_mut(), b) {
                (Some(x), Some(y)) => x.extend_from_slice(y),
                (None, Some(y)) if was_empty => *a = Some(y.clone()),
                _ => *a = None,
            }
        }
        merge(&mut self.normals, &other.normals, was_empty);
        merge(&mut self.colors, &other.colors, was_empty);
        merge(&mut self.pixels, &other.pixels, was_empty);
        self.points.extend_from_slice(&other.points);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validate_and_select() {
        let mut c =
            PointCloud::from_points(vec![Point3::new(0.0, 0.0, 1.0), Point3::new(1.0, 2.0, 3.0)]);
        c.pixels = Some(vec![5, 9]);
        assert!(c.validate().is_ok());
        let s = c.select(&[1]);
        assert_eq!(s.points, vec![Point3::new(1.0, 2.0, 3.0)]);
        assert_eq!(s.pixels, Some(vec![9]));
        c.normals = Some(vec![Vector3::z()]);
        assert!(c.validate().is_err());
        let bad = PointCloud::from_points(vec![Point3::new(f32::NAN, 0.0, 0.0)]);
        assert!(bad.validate().is_err());
        assert_eq!(c.bounds().unwrap().1, Point3::new(1.0, 2.0, 3.0));
    }
}
