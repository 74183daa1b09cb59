//! Property tests of npr-io's readers and writers.

use std::path::Path;

use npr_geom::{DVec3, TriMesh};
use npr_io::obj::{parse_obj, write_obj_to};
use proptest::prelude::*;

proptest! {
    #[test]
    fn obj_write_read_round_trips(
        coords in prop::collection::vec(prop::array::uniform3(prop::num::f64::NORMAL | prop::num::f64::ZERO), 3..40),
        faces in prop::collection::vec(prop::array::uniform3(0u32..3), 1..20),
    ) {
        let n = coords.len() as u32;
        let positions: Vec<DVec3> = coords.into_iter().map(DVec3::from_array).collect();
        let faces: Vec<[u32; 3]> = faces.into_iter().map(|f| f.map(|i| i % n)).collect();
        let mesh = TriMesh::new("m", positions, faces).unwrap();
        let mut text = Vec::new();
        write_obj_to(&mut text, &mesh).unwrap();
        let back = parse_obj(&text, Path::new("m.obj")).unwrap();
        prop_assert_eq!(back.positions(), mesh.positions());
        prop_assert_eq!(back.faces(), mesh.faces());
    }
}
