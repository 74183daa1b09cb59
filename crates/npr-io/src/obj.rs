//! Wavefront OBJ reading and writing.
//!
//! Reading keeps the file's vertex order exactly (poses of one template are matched by vertex
//! index, so a loader that reorders or drops vertices would silently break correspondence) and
//! keeps unreferenced vertices so that validation can report them. Polygons are triangulated as
//! fans; `v/vt/vn`, `v//vn` and negative (relative) indices are accepted; texture coordinates,
//! normals, groups, materials and other statements are ignored.
//!
//! Output of [`read_obj`]: `V  #V by 3` in file order, `F  #F by 3`.

use std::io::{BufWriter, Write};
use std::path::Path;

use glam::DVec3;

use npr_geom::{GeomError, Result, TriMesh};

/// Reads an OBJ file; the mesh is named after the path.
pub fn read_obj(path: impl AsRef<Path>) -> Result<TriMesh> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| GeomError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_obj(&bytes, path)
}

/// Parses OBJ text; `path` names the source in errors and becomes the mesh name.
pub fn parse_obj(bytes: &[u8], path: &Path) -> Result<TriMesh> {
    let error = |line: usize, message: String| GeomError::Obj {
        path: path.to_path_buf(),
        line,
        message,
    };
    let text = std::str::from_utf8(bytes).map_err(|e| {
        let line = bytes[..e.valid_up_to()]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1;
        error(
            line,
            "the file is not UTF-8 text; is it a binary or compressed file?".into(),
        )
    })?;
    let mut positions: Vec<DVec3> = Vec::new();
    let mut faces: Vec<[u32; 3]> = Vec::new();
    let mut polygon: Vec<u32> = Vec::with_capacity(8);
    for (number, raw) in text.lines().enumerate() {
        let line_no = number + 1;
        let line = raw.split('#').next().unwrap_or("").trim();
        let mut tokens = line.split_ascii_whitespace();
        match tokens.next() {
            Some("v") => {
                let mut xyz = [0.0; 3];
                for (axis, slot) in xyz.iter_mut().enumerate() {
                    let token = tokens.next().ok_or_else(|| {
                        error(
                            line_no,
                            format!(
                                "vertex {} has {axis} coordinates, it needs 3 (is the file truncated?)",
                                positions.len() + 1
                            ),
                        )
                    })?;
                    *slot = token.parse::<f64>().map_err(|_| {
                        error(
                            line_no,
                            format!("vertex coordinate `{token}` is not a number"),
                        )
                    })?;
                }
                positions.push(DVec3::from_array(xyz));
            }
            Some("f") => {
                polygon.clear();
                for token in tokens {
                    polygon
                        .push(face_vertex(token, positions.len()).map_err(|m| error(line_no, m))?);
                }
                if polygon.len() < 3 {
                    return Err(error(
                        line_no,
                        format!(
                            "face {} has {} vertices, it needs at least 3 (is the file truncated?)",
                            faces.len() + 1,
                            polygon.len()
                        ),
                    ));
                }
                faces.extend(
                    (1..polygon.len() - 1).map(|i| [polygon[0], polygon[i], polygon[i + 1]]),
                );
            }
            _ => {}
        }
    }
    if faces.is_empty() {
        return Err(error(
            0,
            format!(
                "no faces found ({} vertices); an OBJ mesh needs `f` lines",
                positions.len()
            ),
        ));
    }
    TriMesh::new(path.display().to_string(), positions, faces)
}

/// The 0-based vertex index of one `f` token (`i`, `i/t`, `i//n` or `i/t/n`).
///
/// Indices must refer to vertices defined above the face (OBJ's rule, which also makes a face
/// index past the end of a truncated file an error at the right line).
fn face_vertex(token: &str, defined: usize) -> std::result::Result<u32, String> {
    let index_text = token.split('/').next().unwrap_or("");
    let index: i64 = index_text
        .parse()
        .map_err(|_| format!("face vertex `{token}` does not start with an integer index"))?;
    let zero_based = match index {
        i if i > 0 => i - 1,
        i if i < 0 => defined as i64 + i,
        _ => return Err("face vertex index 0 is invalid: OBJ indices start at 1".into()),
    };
    if zero_based < 0 || zero_based >= defined as i64 {
        return Err(format!(
            "face vertex index {index} is out of range: {defined} vertices are defined before this face"
        ));
    }
    u32::try_from(zero_based).map_err(|_| format!("face vertex index {index} exceeds 32 bits"))
}

/// Writes `mesh` as OBJ with `v` and `f` lines; coordinates are written with the shortest text
/// that reads back to the same f64, so write → read round-trips exactly.
pub fn write_obj(path: impl AsRef<Path>, mesh: &TriMesh) -> Result<()> {
    let path = path.as_ref();
    let io_error = |source| GeomError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::create(path).map_err(io_error)?;
    let mut out = BufWriter::new(file);
    write_obj_to(&mut out, mesh).map_err(io_error)?;
    out.flush().map_err(io_error)
}

/// Writes `mesh` as OBJ text to any writer.
pub fn write_obj_to(out: &mut impl Write, mesh: &TriMesh) -> std::io::Result<()> {
    writeln!(
        out,
        "# {} vertices, {} faces",
        mesh.vertex_count(),
        mesh.face_count()
    )?;
    for p in mesh.positions() {
        writeln!(out, "v {:?} {:?} {:?}", p.x, p.y, p.z)?;
    }
    for [a, b, c] in mesh.faces() {
        writeln!(out, "f {} {} {}", a + 1, b + 1, c + 1)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<TriMesh> {
        parse_obj(text.as_bytes(), Path::new("test.obj"))
    }

    #[test]
    fn reads_quads_normals_and_negative_indices() {
        let m = parse(
            "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1 4//1\nv 5 5 5 # unused\nf -5/1/1 -4 -3\n",
        )
        .unwrap();
        assert_eq!(m.vertex_count(), 5);
        assert_eq!(m.faces(), &[[0, 1, 2], [0, 2, 3], [0, 1, 2]]);
    }

    #[test]
    fn errors_name_file_and_line() {
        let e = parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n").unwrap_err();
        assert!(matches!(e, GeomError::Obj { line: 4, .. }), "{e}");
        assert!(e.to_string().starts_with("test.obj:4:"), "{e}");
        let e = parse("v 0 0 0\nv 1 0 0\nv 0 1").unwrap_err();
        assert!(matches!(e, GeomError::Obj { line: 3, .. }), "{e}");
        assert!(e.to_string().contains("truncated"));
        let e = parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2").unwrap_err();
        assert!(matches!(e, GeomError::Obj { line: 4, .. }), "{e}");
        let e = parse("v 0 0 x\n").unwrap_err();
        assert!(e.to_string().contains("`x`"), "{e}");
        assert!(matches!(
            parse("v 0 0 0\n"),
            Err(GeomError::Obj { line: 0, .. })
        ));
        assert!(matches!(
            parse_obj(&[0xff, 0xfe, 0], Path::new("b.obj")),
            Err(GeomError::Obj { line: 1, .. })
        ));
        let e = parse("v 0 0 0\nv 1 0 0\nv 0 1 nan\nf 1 2 3\n").unwrap_err();
        assert!(
            matches!(e, GeomError::NonFiniteCoordinate { vertex: 2, .. }),
            "{e}"
        );
    }

    #[test]
    fn write_read_round_trip_is_exact() {
        let m = TriMesh::new(
            "t",
            vec![
                DVec3::new(0.1, -1e-300, 1.0 / 3.0),
                DVec3::new(1e17, 2.5, -0.0),
                DVec3::Y,
            ],
            vec![[0, 1, 2]],
        )
        .unwrap();
        let mut text = Vec::new();
        write_obj_to(&mut text, &m).unwrap();
        let back = parse_obj(&text, Path::new("t.obj")).unwrap();
        assert_eq!(back.positions(), m.positions());
        assert_eq!(back.faces(), m.faces());
    }
}
