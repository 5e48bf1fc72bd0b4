//! GraspNet-1Billion interop: grasp arrays in graspnetAPI's `.npy` layout.
//!
//! graspnetAPI's `GraspGroup.save_npy` writes `np.save(path, array)` where
//! `array` is `N × 17` with rows `[score, width, height, depth, R (3×3,
//! row-major), t (3), object_id]` (see [`langgrasp_core::grasp`] for the
//! axis permutation between GraspNet's rotation and our grasp frame).
//! This module reads and writes that file format by hand (the `.npy`
//! format is a magic string, a version, a Python-literal header and the raw
//! array), so grasps from any GraspNet-format detector can enter the
//! pipeline and ours can be scored with graspnetAPI.
//!
//! Accepted on read: format versions 1.0, 2.0 and 3.0; dtypes `<f4`, `>f4`,
//! `<f8`, `>f8` (graspnetAPI's own arrays are float64, GSNet's outputs
//! float32); C or Fortran order; shape `(N, 17)` (or `(17,)` for one
//! grasp). Written: version 1.0, `<f4`, C order, shape `(N, 17)`, the
//! header padded with spaces to a multiple of 64 bytes as numpy does.

use crate::error::GraspError;
use langgrasp_core::Grasp;
use langgrasp_core::grasp::GRASPNET_ROW_LEN;
use std::path::Path;

/// One GraspNet grasp row.
pub type GraspNetRow = [f32; GRASPNET_ROW_LEN];

/// The object id graspnetAPI uses for "unknown object".
pub const UNKNOWN_OBJECT_ID: f32 = -1.0;

const MAGIC: &[u8; 6] = b"\x93NUMPY";
/// Largest header accepted (numpy itself refuses headers beyond 10 000
/// bytes unless told otherwise).
const MAX_HEADER_LEN: usize = 1 << 20;
/// Largest number of rows accepted (64 M grasps, 4.3 GiB as float32).
const MAX_ROWS: usize = 1 << 26;

/// Encodes rows as a `.npy` version 1.0 file: `<f4`, C order, `(N, 17)`.
pub fn encode_graspnet_npy(rows: &[GraspNetRow]) -> Vec<u8> {
    let dict = format!(
        "{{'descr': '<f4', 'fortran_order': False, 'shape': ({}, {}), }}",
        rows.len(),
        GRASPNET_ROW_LEN
    );
    // magic(6) + version(2) + header_len(2) + dict + padding + '\n' ≡ 0 (mod 64)
    let unpadded = 10 + dict.len() + 1;
    let pad = (64 - unpadded % 64) % 64;
    let header_len = dict.len() + pad + 1;
    let mut out = Vec::with_capacity(10 + header_len + rows.len() * GRASPNET_ROW_LEN * 4);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&[1, 0]);
    // A dict of a few dozen bytes always fits the u16 of version 1.0.
    out.extend_from_slice(&(header_len as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out.extend(std::iter::repeat_n(b' ', pad));
    out.push(b'\n');
    for row in rows {
        for v in row {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Dtype {
    F32 { little: bool },
    F64 { little: bool },
}

impl Dtype {
    fn size(self) -> usize {
        match self {
            Dtype::F32 { .. } => 4,
            Dtype::F64 { .. } => 8,
        }
    }
    fn read(self, b: &[u8]) -> f32 {
        match self {
            Dtype::F32 { little } => {
                let a = [b[0], b[1], b[2], b[3]];
                if little {
                    f32::from_le_bytes(a)
                } else {
                    f32::from_be_bytes(a)
                }
            }
            Dtype::F64 { little } => {
                let a = [b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]];
                let v = if little {
                    f64::from_le_bytes(a)
                } else {
                    f64::from_be_bytes(a)
                };
                v as f32
            }
        }
    }
}

/// The parsed header dictionary.
struct Header {
    dtype: Dtype,
    fortran: bool,
    shape: Vec<usize>,
}

/// A tiny tokenizer for the Python literal numpy writes:
/// `{'descr': '<f4', 'fortran_order': False, 'shape': (3, 17), }`.
struct Lit<'a> {
    s: &'a [u8],
    i: usize,
}

impl<'a> Lit<'a> {
    fn ws(&mut self) {
        while self.i < self.s.len() && self.s[self.i].is_ascii_whitespace() {
            self.i += 1;
        }
    }
    fn eat(&mut self, c: u8) -> bool {
        self.ws();
        if self.s.get(self.i) == Some(&c) {
            self.i += 1;
            true
        } else {
            false
        }
    }
    fn expect(&mut self, c: u8) -> Result<(), GraspError> {
        if self.eat(c) {
            Ok(())
        } else {
            Err(GraspError::npy(format!(
                "malformed header: expected '{}' at byte {}",
                c as char, self.i
            )))
        }
    }
    fn string(&mut self) -> Result<&'a str, GraspError> {
        self.ws();
        let q = match self.s.get(self.i) {
            Some(&q @ (b'\'' | b'"')) => q,
            _ => return Err(GraspError::npy("malformed header: expected a string")),
        };
        let start = self.i + 1;
        let len = self.s[start..]
            .iter()
            .position(|&c| c == q)
            .ok_or_else(|| GraspError::npy("malformed header: unterminated string"))?;
        self.i = start + len + 1;
        std::str::from_utf8(&self.s[start..start + len])
            .map_err(|_| GraspError::npy("malformed header: string is not UTF-8"))
    }
    fn word(&mut self) -> &'a [u8] {
        self.ws();
        let start = self.i;
        while self.i < self.s.len() && self.s[self.i].is_ascii_alphanumeric() {
            self.i += 1;
        }
        &self.s[start..self.i]
    }
    fn shape(&mut self) -> Result<Vec<usize>, GraspError> {
        self.expect(b'(')?;
        let mut dims = Vec::new();
        loop {
            if self.eat(b')') {
                return Ok(dims);
            }
            let w = self.word();
            let w = std::str::from_utf8(w).unwrap_or("");
            let d: usize = w
                .trim_end_matches('L')
                .parse()
                .map_err(|_| GraspError::npy(format!("malformed shape entry '{w}'")))?;
            dims.push(d);
            if dims.len() > 8 {
                return Err(GraspError::npy("shape has too many dimensions"));
            }
            if !self.eat(b',') {
                self.expect(b')')?;
                return Ok(dims);
            }
        }
    }
}

fn parse_header(text: &[u8]) -> Result<Header, GraspError> {
    let mut p = Lit { s: text, i: 0 };
    p.expect(b'{')?;
    let (mut dtype, mut fortran, mut shape) = (None, None, None);
    loop {
        if p.eat(b'}') {
            break;
        }
        let key = p.string()?;
        p.expect(b':')?;
        match key {
            "descr" => {
                let d = p.string()?;
                dtype = Some(match d {
                    "<f4" => Dtype::F32 { little: true },
                    ">f4" => Dtype::F32 { little: false },
                    "<f8" => Dtype::F64 { little: true },
                    ">f8" => Dtype::F64 { little: false },
                    other => {
                        return Err(GraspError::npy(format!(
                            "dtype '{other}' is not float32 or float64"
                        )));
                    }
                });
            }
            "fortran_order" => {
                fortran = Some(match p.word() {
                    b"True" => true,
                    b"False" => false,
                    _ => return Err(GraspError::npy("fortran_order is not True or False")),
                });
            }
            "shape" => shape = Some(p.shape()?),
            other => return Err(GraspError::npy(format!("unknown header key '{other}'"))),
        }
        if !p.eat(b',') {
            p.expect(b'}')?;
            break;
        }
    }
    match (dtype, fortran, shape) {
        (Some(dtype), Some(fortran), Some(shape)) => Ok(Header {
            dtype,
            fortran,
            shape,
        }),
        _ => Err(GraspError::npy(
            "header lacks one of 'descr', 'fortran_order', 'shape'",
        )),
    }
}

/// Decodes a `.npy` buffer holding an `N × 17` float32 or float64 array.
///
/// # Errors
/// [`GraspError::Npy`] for a wrong magic string or version, a malformed or
/// oversized header, a dtype other than float32/float64, a shape other
/// than `(N, 17)`/`(17,)`, an absurd row count, or data shorter or longer
/// than the shape says.
pub fn decode_graspnet_npy(bytes: &[u8]) -> Result<Vec<GraspNetRow>, GraspError> {
    if bytes.len() < 10 || &bytes[..6] != MAGIC {
        return Err(GraspError::npy("not a .npy file (bad magic string)"));
    }
    let (major, minor) = (bytes[6], bytes[7]);
    let (header_len, start) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 => {
            if bytes.len() < 12 {
                return Err(GraspError::npy("truncated header length"));
            }
            let n = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
            (usize::try_from(n).unwrap_or(usize::MAX), 12)
        }
        _ => {
            return Err(GraspError::npy(format!(
                "unsupported format version {major}.{minor}"
            )));
        }
    };
    if header_len > MAX_HEADER_LEN {
        return Err(GraspError::npy(format!(
            "header of {header_len} bytes is implausibly long"
        )));
    }
    let data_start = start + header_len;
    if bytes.len() < data_start {
        return Err(GraspError::npy(format!(
            "truncated header: {} bytes, header needs {data_start}",
            bytes.len()
        )));
    }
    let header = parse_header(&bytes[start..data_start])?;
    let rows = match header.shape.as_slice() {
        [n, c] if *c == GRASPNET_ROW_LEN => *n,
        [c] if *c == GRASPNET_ROW_LEN => 1,
        other => {
            return Err(GraspError::npy(format!(
                "shape {other:?} is not (N, {GRASPNET_ROW_LEN})"
            )));
        }
    };
    if rows > MAX_ROWS {
        return Err(GraspError::npy(format!("{rows} rows is implausibly many")));
    }
    let item = header.dtype.size();
    let need = rows * GRASPNET_ROW_LEN * item;
    let data = &bytes[data_start..];
    if data.len() != need {
        return Err(GraspError::npy(format!(
            "data is {} bytes, shape ({rows}, {GRASPNET_ROW_LEN}) needs {need}",
            data.len()
        )));
    }
    let mut out = vec![[0.0f32; GRASPNET_ROW_LEN]; rows];
    for (r, row) in out.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            let flat = if header.fortran {
                c * rows + r
            } else {
                r * GRASPNET_ROW_LEN + c
            };
            *v = header.dtype.read(&data[flat * item..flat * item + item]);
        }
    }
    Ok(out)
}

/// The GraspNet rows of `grasps`, all with `object_id`.
pub fn grasps_to_rows(grasps: &[Grasp], object_id: f32) -> Vec<GraspNetRow> {
    grasps.iter().map(|g| g.to_graspnet(object_id)).collect()
}

/// Decodes GraspNet rows into grasps (with their object ids).
///
/// # Errors
/// [`GraspError::BadRow`] naming the first row that is not a valid grasp
/// (non-finite values, a rotation that is not a proper rotation, negative
/// width or height).
pub fn rows_to_grasps(rows: &[GraspNetRow]) -> Result<Vec<(Grasp, f32)>, GraspError> {
    rows.iter()
        .enumerate()
        .map(|(i, r)| {
            Grasp::from_graspnet(r).map_err(|e| GraspError::BadRow {
                row: i,
                reason: e.to_string(),
            })
        })
        .collect()
}

/// Saves grasps as a graspnetAPI `.npy` file (`GraspGroup().from_npy(path)`
/// reads it back), every row with `object_id`
/// ([`UNKNOWN_OBJECT_ID`] when there is none).
///
/// # Errors
/// [`GraspError::Io`] when the file cannot be written.
pub fn save_graspnet_npy(
    path: impl AsRef<Path>,
    grasps: &[Grasp],
    object_id: f32,
) -> Result<(), GraspError> {
    let path = path.as_ref();
    std::fs::write(
        path,
        encode_graspnet_npy(&grasps_to_rows(grasps, object_id)),
    )
    .map_err(|source| GraspError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// Loads a graspnetAPI `.npy` grasp array (as written by
/// `GraspGroup.save_npy`) into grasps with their object ids.
///
/// # Errors
/// [`GraspError::Io`] when the file cannot be read, the errors of
/// [`decode_graspnet_npy`] and [`rows_to_grasps`] otherwise.
pub fn load_graspnet_npy(path: impl AsRef<Path>) -> Result<Vec<(Grasp, f32)>, GraspError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| GraspError::Io {
        path: path.display().to_string(),
        source,
    })?;
    rows_to_grasps(&decode_graspnet_npy(&bytes)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};

    fn grasp(i: usize) -> Grasp {
        let f = i as f32;
        Grasp {
            pose: Isometry3::from_parts(
                Translation3::new(0.01 * f, -0.02, 0.5 + 0.001 * f),
                UnitQuaternion::from_euler_angles(0.1 * f, -0.4, 1.0 + 0.2 * f),
            ),
            width_m: 0.03 + 0.001 * f,
            depth_m: 0.02,
            height_m: 0.02,
            score: 0.9 - 0.01 * f,
            target: None,
        }
    }

    #[test]
    fn header_is_numpy_compatible() {
        let bytes = encode_graspnet_npy(&grasps_to_rows(&[grasp(0), grasp(1)], 3.0));
        assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00");
        let hl = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + hl) % 64, 0, "numpy pads the header to 64 bytes");
        let header = std::str::from_utf8(&bytes[10..10 + hl]).unwrap();
        assert!(header.starts_with("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 17), }"));
        assert!(header.ends_with('\n'));
        assert_eq!(bytes.len(), 10 + hl + 2 * 17 * 4);
    }

    #[test]
    fn round_trip_keeps_the_grasps() {
        let gs: Vec<Grasp> = (0..5).map(grasp).collect();
        let back = rows_to_grasps(
            &decode_graspnet_npy(&encode_graspnet_npy(&grasps_to_rows(&gs, 7.0))).unwrap(),
        )
        .unwrap();
        assert_eq!(back.len(), 5);
        for (g, (b, id)) in gs.iter().zip(&back) {
            assert_eq!(*id, 7.0);
            assert!(b.pose.rotation.angle_to(&g.pose.rotation) < 1e-5);
            assert!((b.center() - g.center()).norm() < 1e-6);
            assert_eq!((b.width_m, b.score), (g.width_m, g.score));
        }
        // empty arrays are valid too
        assert!(
            decode_graspnet_npy(&encode_graspnet_npy(&[]))
                .unwrap()
                .is_empty()
        );
    }

    /// Builds a `.npy` buffer with an arbitrary header and payload.
    fn raw(version: u8, dict: &str, payload: &[u8]) -> Vec<u8> {
        let mut v = MAGIC.to_vec();
        v.extend_from_slice(&[version, 0]);
        let h = format!("{dict}\n");
        if version == 1 {
            v.extend_from_slice(&(h.len() as u16).to_le_bytes());
        } else {
            v.extend_from_slice(&(h.len() as u32).to_le_bytes());
        }
        v.extend_from_slice(h.as_bytes());
        v.extend_from_slice(payload);
        v
    }

    #[test]
    fn reads_float64_fortran_and_v2() {
        // graspnetAPI's GraspGroup arrays are float64.
        let rows = grasps_to_rows(&[grasp(0), grasp(1), grasp(2)], 1.0);
        let mut c64 = Vec::new();
        for r in &rows {
            for v in r {
                c64.extend_from_slice(&(*v as f64).to_le_bytes());
            }
        }
        let d = "{'descr': '<f8', 'fortran_order': False, 'shape': (3, 17), }";
        assert_eq!(decode_graspnet_npy(&raw(1, d, &c64)).unwrap(), rows);
        assert_eq!(decode_graspnet_npy(&raw(2, d, &c64)).unwrap(), rows);
        // Fortran order, big-endian float32
        let mut f32be = Vec::new();
        for c in 0..17 {
            for r in &rows {
                f32be.extend_from_slice(&r[c].to_be_bytes());
            }
        }
        let d = "{\"descr\": \">f4\", \"fortran_order\": True, \"shape\": (3, 17)}";
        assert_eq!(decode_graspnet_npy(&raw(1, d, &f32be)).unwrap(), rows);
        // one grasp saved as a 1-D array
        let one: Vec<u8> = rows[0].iter().flat_map(|v| v.to_le_bytes()).collect();
        let d = "{'descr': '<f4', 'fortran_order': False, 'shape': (17,), }";
        assert_eq!(
            decode_graspnet_npy(&raw(1, d, &one)).unwrap(),
            vec![rows[0]]
        );
    }

    #[test]
    fn rejects_malformed_files() {
        let good = encode_graspnet_npy(&grasps_to_rows(&[grasp(0), grasp(1)], 0.0));
        // truncated data, trailing data, truncated header, bad magic
        for bad in [
            &good[..good.len() - 1],
            &good[..40],
            &good[..9],
            b"\x93NUMPZ\x01\x00\x10\x00".as_slice(),
        ] {
            assert!(matches!(
                decode_graspnet_npy(bad),
                Err(GraspError::Npy { .. })
            ));
        }
        let mut longer = good.clone();
        longer.extend_from_slice(&[0; 4]);
        assert!(decode_graspnet_npy(&longer).is_err());
        let cases = [
            "{'descr': '<i4', 'fortran_order': False, 'shape': (0, 17), }",
            "{'descr': '<f4', 'fortran_order': False, 'shape': (0, 16), }",
            "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 17, 1), }",
            "{'descr': '<f4', 'fortran_order': Maybe, 'shape': (0, 17), }",
            "{'descr': '<f4', 'shape': (0, 17), }",
            "{'descr': '<f4', 'fortran_order': False, 'shape': (99999999999999999999, 17), }",
            "{'descr': '<f4', 'fortran_order': False, 'shape': (1000000000000, 17), }",
            "{'descr': '<f4', 'fortran_order': False, 'shape': (0, 17)",
            "{'descr: '<f4'}",
            "",
        ];
        for d in cases {
            assert!(
                matches!(
                    decode_graspnet_npy(&raw(1, d, &[])),
                    Err(GraspError::Npy { .. })
                ),
                "{d}"
            );
        }
        // header length pointing past the end
        let mut v = MAGIC.to_vec();
        v.extend_from_slice(&[2, 0, 0xff, 0xff, 0xff, 0x7f]);
        assert!(decode_graspnet_npy(&v).is_err());
        // version 9
        let mut v9 = good.clone();
        v9[6] = 9;
        assert!(decode_graspnet_npy(&v9).is_err());
        // a row with a broken rotation is a typed row error
        let mut rows = grasps_to_rows(&[grasp(0), grasp(1)], 0.0);
        rows[1][4] = 5.0;
        assert!(matches!(
            rows_to_grasps(&rows),
            Err(GraspError::BadRow { row: 1, .. })
        ));
    }

    #[test]
    fn file_round_trip_and_io_errors() {
        let dir = std::env::temp_dir().join(format!("langgrasp-npy-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("grasps.npy");
        save_graspnet_npy(&path, &[grasp(3)], UNKNOWN_OBJECT_ID).unwrap();
        let back = load_graspnet_npy(&path).unwrap();
        assert_eq!(back.len(), 1);
        assert_eq!(back[0].1, -1.0);
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(matches!(
            load_graspnet_npy(dir.join("missing.npy")),
            Err(GraspError::Io { .. })
        ));
    }
}
