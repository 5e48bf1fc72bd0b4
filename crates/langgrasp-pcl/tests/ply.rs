//! PLY round trips and malformed files.

use langgrasp_core::PointCloud;
use langgrasp_core::nalgebra::{Point3, Vector3};
use langgrasp_pcl::{PclError, PlyFormat, read_ply, read_ply_bytes, write_ply, write_ply_bytes};

fn sample(normals: bool, colors: bool, pixels: bool) -> PointCloud {
    let n = 17;
    let mut c = PointCloud::from_points(
        (0..n)
            .map(|i| {
                Point3::new(
                    i as f32 * 0.1 - 0.7,
                    1.0 / (i as f32 + 3.0),
                    0.5 + i as f32 * 1e-4,
                )
            })
            .collect(),
    );
    if normals {
        c.normals = Some(
            (0..n)
                .map(|i| Vector3::new(0.0, (i as f32).sin(), (i as f32).cos()))
                .collect(),
        );
    }
    if colors {
        c.colors = Some((0..n).map(|i| [i as u8 * 15, 255 - i as u8, 7]).collect());
    }
    if pixels {
        c.pixels = Some((0..n).map(|i| i as u32 * 1000 + 3).collect());
    }
    c
}

fn is_ply_err(r: Result<PointCloud, PclError>, needle: &str) {
    match r {
        Err(PclError::Ply { reason, .. }) => {
            assert!(reason.contains(needle), "{reason:?} lacks {needle:?}")
        }
        other => panic!("expected a PLY error with {needle:?}, got {other:?}"),
    }
}

#[test]
fn round_trips_exactly() {
    for fmt in [PlyFormat::Ascii, PlyFormat::BinaryLittleEndian] {
        for (n, c, p) in [
            (false, false, false),
            (true, false, false),
            (false, true, false),
            (true, true, true),
        ] {
            let cloud = sample(n, c, p);
            let bytes = write_ply_bytes(&cloud, fmt).unwrap();
            let back = read_ply_bytes(&bytes, "mem").unwrap();
            assert_eq!(back, cloud, "{fmt:?} {n} {c} {p}");
        }
        let empty = write_ply_bytes(&PointCloud::new(), fmt).unwrap();
        assert!(read_ply_bytes(&empty, "mem").unwrap().is_empty());
    }
    let dir = std::env::temp_dir().join(format!("langgrasp-pcl-ply-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("c.ply");
    let cloud = sample(true, true, false);
    write_ply(&path, &cloud, PlyFormat::BinaryLittleEndian).unwrap();
    assert_eq!(read_ply(&path).unwrap(), cloud);
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(matches!(
        read_ply(dir.join("missing.ply")),
        Err(PclError::Io { .. })
    ));
}

#[test]
fn reads_foreign_files() {
    // Doubles, properties in another order, CRLF line endings, a zero-count face element.
    let text = "ply\r\nformat ascii 1.0\r\ncomment from elsewhere\r\nelement vertex 2\r\nproperty uchar red\r\nproperty uchar green\r\nproperty uchar blue\r\nproperty double z\r\nproperty double y\r\nproperty double x\r\nelement face 0\r\nproperty list uchar int vertex_indices\r\nend_header\r\n1 2 3 0.5 0.25 0.125\r\n4 5 6 1 2 3\r\n";
    let c = read_ply_bytes(text.as_bytes(), "mem").unwrap();
    assert_eq!(
        c.points,
        vec![Point3::new(0.125, 0.25, 0.5), Point3::new(3.0, 2.0, 1.0)]
    );
    assert_eq!(c.colors, Some(vec![[1, 2, 3], [4, 5, 6]]));
    let mut bin = b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty double x\nproperty float y\nproperty float z\nend_header\n".to_vec();
    bin.extend_from_slice(&1.5f64.to_le_bytes());
    bin.extend_from_slice(&2.5f32.to_le_bytes());
    bin.extend_from_slice(&(-3.0f32).to_le_bytes());
    assert_eq!(
        read_ply_bytes(&bin, "mem").unwrap().points,
        vec![Point3::new(1.5, 2.5, -3.0)]
    );
}

#[test]
fn truncated_and_lying_files_are_typed_errors() {
    let cloud = sample(true, true, false);
    let bin = write_ply_bytes(&cloud, PlyFormat::BinaryLittleEndian).unwrap();
    is_ply_err(read_ply_bytes(&bin[..bin.len() - 5], "mem"), "truncated");
    let mut extra = bin.clone();
    extra.extend_from_slice(&[0; 27]);
    is_ply_err(read_ply_bytes(&extra, "mem"), "count is wrong");
    let text = String::from_utf8(write_ply_bytes(&cloud, PlyFormat::Ascii).unwrap()).unwrap();
    let cut: String = text
        .lines()
        .take(text.lines().count() - 3)
        .collect::<Vec<_>>()
        .join("\n");
    is_ply_err(read_ply_bytes(cut.as_bytes(), "mem"), "truncated");
    let lie = text.replace("element vertex 17", "element vertex 12");
    is_ply_err(read_ply_bytes(lie.as_bytes(), "mem"), "count is wrong");
    // A header cut before end_header.
    is_ply_err(read_ply_bytes(&bin[..40], "mem"), "end_header");
    is_ply_err(read_ply_bytes(b"", "mem"), "end_header");
    // Huge counts are refused before any allocation.
    for n in [
        "18446744073709551615",
        "4000000000000",
        "99999999999999999999999",
    ] {
        let b = text.replace("element vertex 17", &format!("element vertex {n}"));
        assert!(
            matches!(
                read_ply_bytes(b.as_bytes(), "mem"),
                Err(PclError::Ply { .. })
            ),
            "{n}"
        );
        let b = String::from_utf8_lossy(&bin)
            .replace("element vertex 17", &format!("element vertex {n}"));
        assert!(
            matches!(
                read_ply_bytes(b.as_bytes(), "mem"),
                Err(PclError::Ply { .. })
            ),
            "{n}"
        );
    }
}

#[test]
fn unsupported_headers_are_typed_errors() {
    let head = |props: &str, fmt: &str| {
        format!("ply\nformat {fmt} 1.0\nelement vertex 1\n{props}end_header\n0 0 0\n")
    };
    let xyz = "property float x\nproperty float y\nproperty float z\n";
    is_ply_err(
        read_ply_bytes(
            head(&format!("{xyz}property float intensity\n"), "ascii").as_bytes(),
            "m",
        ),
        "unknown vertex property",
    );
    is_ply_err(
        read_ply_bytes(
            head(&format!("{xyz}property list uchar int idx\n"), "ascii").as_bytes(),
            "m",
        ),
        "list",
    );
    is_ply_err(
        read_ply_bytes(head(xyz, "binary_big_endian").as_bytes(), "m"),
        "unsupported format",
    );
    is_ply_err(
        read_ply_bytes(
            head("property float x\nproperty float y\n", "ascii").as_bytes(),
            "m",
        ),
        "x, y, z",
    );
    is_ply_err(
        read_ply_bytes(
            head(
                &format!("{xyz}property float red\nproperty float green\nproperty float blue\n"),
                "ascii",
            )
            .as_bytes(),
            "m",
        ),
        "cannot be of type",
    );
    is_ply_err(
        read_ply_bytes(
            head(&format!("{xyz}property float nx\n"), "ascii").as_bytes(),
            "m",
        ),
        "all three",
    );
    is_ply_err(
        read_ply_bytes(
            head(&format!("{xyz}property float x\n"), "ascii").as_bytes(),
            "m",
        ),
        "twice",
    );
    is_ply_err(
        read_ply_bytes(
            head(&format!("{xyz}property int128 q\n"), "ascii").as_bytes(),
            "m",
        ),
        "unsupported property type",
    );
    is_ply_err(
        read_ply_bytes(b"plx\nformat ascii 1.0\nend_header\n", "m"),
        "magic",
    );
    is_ply_err(
        read_ply_bytes(b"ply\nformat ascii 1.0\nelement face 3\nend_header\n", "m"),
        "unsupported element",
    );
    is_ply_err(read_ply_bytes(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\nnan 0 0\n", "m"), "non-finite");
    is_ply_err(read_ply_bytes(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 zero\n", "m"), "bad value");
    is_ply_err(read_ply_bytes(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0 0\n", "m"), "more values");
    let mut long = b"ply\nformat ascii 1.0\n".to_vec();
    long.extend(
        std::iter::repeat_n(b"comment padding padding padding\n".iter().copied(), 3000).flatten(),
    );
    is_ply_err(read_ply_bytes(&long, "m"), "64 KiB");
    let bad = PointCloud {
        normals: Some(vec![]),
        ..sample(false, false, false)
    };
    assert!(matches!(
        write_ply_bytes(&bad, PlyFormat::Ascii),
        Err(PclError::InvalidCloud { .. })
    ));
}
