//! PLY point clouds: read and write, ASCII and binary little-endian.
//!
//! Written files hold one `vertex` element with `float x y z`, then
//! `float nx ny nz` when the cloud has normals, `uchar red green blue` when
//! it has colours, and `uint pixel` (langgrasp's source-pixel index; other
//! readers ignore it) when it has pixel indices.
//!
//! The reader accepts exactly those vertex properties, in any order and
//! with `x y z` as `float`/`float32`/`double`/`float64`, normals likewise,
//! colours as `uchar`/`uint8`, `pixel` as `uint`/`uint32`; other elements
//! only with a count of zero. Everything else is a [`PclError::Ply`]:
//! unknown or list properties, big-endian data, a count larger than the
//! data (truncated file) or smaller (trailing data), a header over 64 KiB,
//! non-finite coordinates. Memory is never reserved from the header's count
//! alone: the count is first checked against the bytes actually present.

use crate::error::{PclError, check_cloud};
use langgrasp_core::PointCloud;
use nalgebra::{Point3, Vector3};
use std::fmt::Write as _;
use std::path::Path;

/// The largest header accepted, bytes.
pub const MAX_HEADER_BYTES: usize = 64 * 1024;

/// PLY encodings this module writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PlyFormat {
    /// `format ascii 1.0`.
    Ascii,
    /// `format binary_little_endian 1.0`.
    BinaryLittleEndian,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scalar {
    F32,
    F64,
    U8,
    U32,
}

impl Scalar {
    fn parse(s: &str) -> Option<Scalar> {
        Some(match s {
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            "uchar" | "uint8" => Scalar::U8,
            "uint" | "uint32" => Scalar::U32,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Scalar::F32 | Scalar::U32 => 4,
            Scalar::F64 => 8,
            Scalar::U8 => 1,
        }
    }
}

/// The channel slot a property fills.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Slot {
    Pos(usize),
    Normal(usize),
    Color(usize),
    Pixel,
}

struct Header {
    binary: bool,
    count: usize,
    props: Vec<(Slot, Scalar)>,
    body: usize,
}

fn err(path: &str, reason: impl Into<String>) -> PclError {
    PclError::Ply {
        path: path.to_string(),
        reason: reason.into(),
    }
}

fn parse_header(bytes: &[u8], path: &str) -> Result<Header, PclError> {
    const END: &[u8] = b"\nend_header";
    let limit = bytes.len().min(MAX_HEADER_BYTES);
    let found = bytes[..limit].windows(END.len()).position(|w| w == END);
    // `end` is the index of "end_header" at the start of a line.
    let Some(end) = found.map(|i| i + 1) else {
        return Err(err(
            path,
            if bytes.len() > MAX_HEADER_BYTES {
                "no end_header in the first 64 KiB".to_string()
            } else {
                "no end_header (truncated or not a PLY file)".to_string()
            },
        ));
    };
    // The body starts after "end_header" and its line ending (\n or \r\n).
    let mut body = end + END.len() - 1;
    if bytes.get(body) == Some(&b'\r') {
        body += 1;
    }
    if bytes.get(body) != Some(&b'\n') {
        return Err(err(path, "end_header is not followed by a line ending"));
    }
    body += 1;
    let text = std::str::from_utf8(&bytes[..end])
        .map_err(|_| err(path, "the header is not valid UTF-8"))?;
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, l)) if l.trim_end() == "ply" => {}
        _ => return Err(err(path, "missing the 'ply' magic line")),
    }
    let mut binary = None;
    let mut count = None;
    let mut props: Vec<(Slot, Scalar)> = Vec::new();
    let mut in_vertex = false;
    let mut skip_element = false;
    for (no, line) in lines {
        let at = |reason: String| err(path, format!("header line {}: {reason}", no + 1));
        let f: Vec<&str> = line.split_whitespace().collect();
        match f.as_slice() {
            [] => {}
            ["comment", ..] | ["obj_info", ..] => {}
            ["format", fmt, ver] => {
                if *ver != "1.0" {
                    return Err(at(format!("unsupported PLY version {ver}")));
                }
                binary = Some(match *fmt {
                    "ascii" => false,
                    "binary_little_endian" => true,
                    other => return Err(at(format!("unsupported format {other}"))),
                });
            }
            ["element", name, n] => {
                let n: u64 = n
                    .parse()
                    .map_err(|_| at(format!("element count '{n}' is not a number")))?;
                if *name == "vertex" {
                    if count.is_some() {
                        return Err(at("a second vertex element".into()));
                    }
                    let n = usize::try_from(n)
                        .map_err(|_| at(format!("vertex count {n} is too large")))?;
                    count = Some(n);
                    in_vertex = true;
                    skip_element = false;
                } else if n == 0 {
                    in_vertex = false;
                    skip_element = true;
                } else {
                    return Err(at(format!("unsupported element '{name}' with {n} items")));
                }
            }
            ["property", "list", ..] if in_vertex => {
                return Err(at("list properties are not supported on vertices".into()));
            }
            ["property", ..] if skip_element => {}
            ["property", ty, name] if in_vertex => {
                let scalar = Scalar::parse(ty)
                    .ok_or_else(|| at(format!("unsupported property type '{ty}'")))?;
                let slot = match *name {
                    "x" => Slot::Pos(0),
                    "y" => Slot::Pos(1),
                    "z" => Slot::Pos(2),
                    "nx" => Slot::Normal(0),
                    "ny" => Slot::Normal(1),
                    "nz" => Slot::Normal(2),
                    "red" => Slot::Color(0),
                    "green" => Slot::Color(1),
                    "blue" => Slot::Color(2),
                    "pixel" => Slot::Pixel,
                    other => return Err(at(format!("unknown vertex property '{other}'"))),
                };
                let ok = match slot {
                    Slot::Pos(_) | Slot::Normal(_) => matches!(scalar, Scalar::F32 | Scalar::F64),
                    Slot::Color(_) => scalar == Scalar::U8,
                    Slot::Pixel => scalar == Scalar::U32,
                };
                if !ok {
                    return Err(at(format!("property {name} cannot be of type {ty}")));
                }
                if props.iter().any(|(s, _)| *s == slot) {
                    return Err(at(format!("property {name} appears twice")));
                }
                props.push((slot, scalar));
            }
            _ => return Err(at(format!("unexpected header line '{line}'"))),
        }
    }
    let binary = binary.ok_or_else(|| err(path, "no format line"))?;
    let count = count.ok_or_else(|| err(path, "no vertex element"))?;
    for slot in [Slot::Pos(0), Slot::Pos(1), Slot::Pos(2)] {
        if !props.iter().any(|(s, _)| *s == slot) {
            return Err(err(path, "the vertex element lacks one of x, y, z"));
        }
    }
    for group in [
        [Slot::Normal(0), Slot::Normal(1), Slot::Normal(2)],
        [Slot::Color(0), Slot::Color(1), Slot::Color(2)],
    ] {
        let present = group
            .iter()
            .filter(|g| props.iter().any(|(s, _)| s == *g))
            .count();
        if present != 0 && present != 3 {
            return Err(err(path, "normals and colours need all three components"));
        }
    }
    Ok(Header {
        binary,
        count,
        props,
        body,
    })
}

/// Accumulates decoded vertices.
struct Builder {
    cloud: PointCloud,
    has_normals: bool,
    has_colors: bool,
    has_pixels: bool,
}

impl Builder {
    fn new(h: &Header, capacity: usize) -> Self {
        let has = |f: fn(&Slot) -> bool| h.props.iter().any(|(s, _)| f(s));
        let has_normals = has(|s| matches!(s, Slot::Normal(_)));
        let has_colors = has(|s| matches!(s, Slot::Color(_)));
        let has_pixels = has(|s| matches!(s, Slot::Pixel));
        Builder {
            cloud: PointCloud {
                points: Vec::with_capacity(capacity),
                normals: has_normals.then(|| Vec::with_capacity(capacity)),
                colors: has_colors.then(|| Vec::with_capacity(capacity)),
                pixels: has_pixels.then(|| Vec::with_capacity(capacity)),
            },
            has_normals,
            has_colors,
            has_pixels,
        }
    }

    fn push(
        &mut self,
        pos: [f64; 3],
        nrm: [f64; 3],
        col: [u8; 3],
        pixel: u32,
        i: usize,
        path: &str,
    ) -> Result<(), PclError> {
        let p = Point3::new(pos[0] as f32, pos[1] as f32, pos[2] as f32);
        if !p.coords.iter().all(|c| c.is_finite()) {
            return Err(err(path, format!("vertex {i} has a non-finite coordinate")));
        }
        self.cloud.points.push(p);
        if self.has_normals
            && let Some(n) = self.cloud.normals.as_mut()
        {
            n.push(Vector3::new(nrm[0] as f32, nrm[1] as f32, nrm[2] as f32));
        }
        if self.has_colors
            && let Some(c) = self.cloud.colors.as_mut()
        {
            c.push(col);
        }
        if self.has_pixels
            && let Some(px) = self.cloud.pixels.as_mut()
        {
            px.push(pixel);
        }
        Ok(())
    }
}

/// Decodes a PLY file held in memory; `path` only labels errors.
///
/// # Errors
/// [`PclError::Ply`] as described in the module docs.
pub fn read_ply_bytes(bytes: &[u8], path: &str) -> Result<PointCloud, PclError> {
    let h = parse_header(bytes, path)?;
    let body = &bytes[h.body..];
    let mut pos = [0f64; 3];
    let mut nrm = [0f64; 3];
    let mut col = [0u8; 3];
    let mut pixel = 0u32;
    if h.binary {
        let stride: usize = h.props.iter().map(|(_, t)| t.size()).sum();
        let need = h.count.checked_mul(stride).ok_or_else(|| {
            err(
                path,
                format!("vertex count {} overflows the file size", h.count),
            )
        })?;
        if body.len() < need {
            return Err(err(
                path,
                format!(
                    "truncated: {} vertices of {stride} bytes need {need} bytes, {} present",
                    h.count,
                    body.len()
                ),
            ));
        }
        if body.len() > need {
            return Err(err(
                path,
                format!(
                    "{} bytes after the {} declared vertices (the count is wrong)",
                    body.len() - need,
                    h.count
                ),
            ));
        }
        // `need` bytes are present, so `count` is bounded by the file size.
        let mut b = Builder::new(&h, h.count);
        for (i, rec) in body.chunks_exact(stride.max(1)).take(h.count).enumerate() {
            let mut off = 0;
            for &(slot, ty) in &h.props {
                let f = &rec[off..off + ty.size()];
                off += ty.size();
                let le4 = || [f[0], f[1], f[2], f[3]];
                let val = match ty {
                    Scalar::F32 => f64::from(f32::from_le_bytes(le4())),
                    Scalar::F64 => {
                        f64::from_le_bytes([f[0], f[1], f[2], f[3], f[4], f[5], f[6], f[7]])
                    }
                    Scalar::U8 => f64::from(f[0]),
                    Scalar::U32 => f64::from(u32::from_le_bytes(le4())),
                };
                store(slot, val, &mut pos, &mut nrm, &mut col, &mut pixel);
            }
            b.push(pos, nrm, col, pixel, i, path)?;
        }
        Ok(b.cloud)
    } else {
        let text = std::str::from_utf8(body)
            .map_err(|_| err(path, "the ASCII body is not valid UTF-8"))?;
        // Every vertex line needs at least "0 0 0\n": bound the reservation by the data.
        let mut b = Builder::new(&h, h.count.min(body.len() / 6));
        let mut lines = text.lines().filter(|l| !l.trim().is_empty());
        for i in 0..h.count {
            let line = lines.next().ok_or_else(|| {
                err(
                    path,
                    format!("truncated: {} vertices declared, {i} present", h.count),
                )
            })?;
            let mut fields = line.split_whitespace();
            for &(slot, ty) in &h.props {
                let tok = fields
                    .next()
                    .ok_or_else(|| err(path, format!("vertex {i}: too few values")))?;
                let val = match ty {
                    Scalar::F32 | Scalar::F64 => tok.parse::<f64>().ok(),
                    Scalar::U8 => tok.parse::<u8>().ok().map(f64::from),
                    Scalar::U32 => tok.parse::<u32>().ok().map(f64::from),
                }
                .ok_or_else(|| err(path, format!("vertex {i}: bad value '{tok}' for {ty:?}")))?;
                store(slot, val, &mut pos, &mut nrm, &mut col, &mut pixel);
            }
            if fields.next().is_some() {
                return Err(err(
                    path,
                    format!("vertex {i}: more values than properties"),
                ));
            }
            b.push(pos, nrm, col, pixel, i, path)?;
        }
        if lines.next().is_some() {
            return Err(err(
                path,
                format!(
                    "data after the {} declared vertices (the count is wrong)",
                    h.count
                ),
            ));
        }
        Ok(b.cloud)
    }
}

fn store(
    slot: Slot,
    val: f64,
    pos: &mut [f64; 3],
    nrm: &mut [f64; 3],
    col: &mut [u8; 3],
    pixel: &mut u32,
) {
    match slot {
        Slot::Pos(j) => pos[j] = val,
        Slot::Normal(j) => nrm[j] = val,
        Slot::Color(j) => col[j] = val as u8,
        Slot::Pixel => *pixel = val as u32,
    }
}

/// Reads a PLY file.
///
/// # Errors
/// [`PclError::Io`] when the file cannot be read, [`PclError::Ply`] as in
/// [`read_ply_bytes`].
pub fn read_ply(path: impl AsRef<Path>) -> Result<PointCloud, PclError> {
    let path = path.as_ref();
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| PclError::Io {
        path: name.clone(),
        source,
    })?;
    read_ply_bytes(&bytes, &name)
}

/// Encodes a cloud as PLY.
///
/// # Errors
/// [`PclError::InvalidCloud`] for a malformed cloud.
pub fn write_ply_bytes(cloud: &PointCloud, format: PlyFormat) -> Result<Vec<u8>, PclError> {
    check_cloud(cloud)?;
    let mut head = String::from("ply\n");
    head.push_str(match format {
        PlyFormat::Ascii => "format ascii 1.0\n",
        PlyFormat::BinaryLittleEndian => "format binary_little_endian 1.0\n",
    });
    head.push_str("comment written by langgrasp-pcl\n");
    let _ = writeln!(head, "element vertex {}", cloud.len());
    head.push_str("property float x\nproperty float y\nproperty float z\n");
    if cloud.normals.is_some() {
        head.push_str("property float nx\nproperty float ny\nproperty float nz\n");
    }
    if cloud.colors.is_some() {
        head.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
    }
    if cloud.pixels.is_some() {
        head.push_str("property uint pixel\n");
    }
    head.push_str("end_header\n");
    let mut out = head.into_bytes();
    let normals = cloud.normals.as_deref();
    let colors = cloud.colors.as_deref();
    let pixels = cloud.pixels.as_deref();
    match format {
        PlyFormat::BinaryLittleEndian => {
            let stride =
                12 + normals.map_or(0, |_| 12) + colors.map_or(0, |_| 3) + pixels.map_or(0, |_| 4);
            out.reserve(stride * cloud.len());
            for (i, p) in cloud.points.iter().enumerate() {
                for c in [p.x, p.y, p.z] {
                    out.extend_from_slice(&c.to_le_bytes());
                }
                if let Some(n) = normals {
                    for c in [n[i].x, n[i].y, n[i].z] {
                        out.extend_from_slice(&c.to_le_bytes());
                    }
                }
                if let Some(c) = colors {
                    out.extend_from_slice(&c[i]);
                }
                if let Some(px) = pixels {
                    out.extend_from_slice(&px[i].to_le_bytes());
                }
            }
        }
        PlyFormat::Ascii => {
            let mut s = String::with_capacity(40 * cloud.len());
            for (i, p) in cloud.points.iter().enumerate() {
                // `{}` prints the shortest string that parses back to the same f32.
                let _ = write!(s, "{} {} {}", p.x, p.y, p.z);
                if let Some(n) = normals {
                    let _ = write!(s, " {} {} {}", n[i].x, n[i].y, n[i].z);
                }
                if let Some(c) = colors {
                    let _ = write!(s, " {} {} {}", c[i][0], c[i][1], c[i][2]);
                }
                if let Some(px) = pixels {
                    let _ = write!(s, " {}", px[i]);
                }
                s.push('\n');
            }
            out.extend_from_slice(s.as_bytes());
        }
    }
    Ok(out)
}

/// Writes a cloud as a PLY file.
///
/// # Errors
/// [`PclError::InvalidCloud`], or [`PclError::Io`] when the file cannot be written.
pub fn write_ply(
    path: impl AsRef<Path>,
    cloud: &PointCloud,
    format: PlyFormat,
) -> Result<(), PclError> {
    let path = path.as_ref();
    let bytes = write_ply_bytes(cloud, format)?;
    std::fs::write(path, bytes).map_err(|source| PclError::Io {
        path: path.display().to_string(),
        source,
    })
}
