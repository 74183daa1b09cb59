//! End-to-end checks of the rasterizer: coverage against analytic areas, depth order, back-face
//! tint, determinism and the PNG round trip.

use npr_geom::primitives::torus;
use npr_geom::{DVec3, TriMesh};
use npr_render::{
    BACK_FACE_COLOR, Camera, Coloring, Framing, GridOptions, Image, Lens, Orientation, Panel,
    Projection, RenderError, RenderOptions, Rgba, SURFACE_COLOR, View, Wireframe, read_png, render,
    render_grid, render_views, write_png,
};

const WHITE: Rgba = [255, 255, 255, 255];

/// The cube `[-0.5, 0.5]³`, 12 faces counter-clockwise from outside (checked).
fn cube() -> TriMesh {
    let positions = (0..8)
        .map(|i| {
            DVec3::new(
                (i & 1) as f64 - 0.5,
                ((i >> 1) & 1) as f64 - 0.5,
                ((i >> 2) & 1) as f64 - 0.5,
            )
        })
        .collect();
    let faces = vec![
        [0, 2, 1],
        [1, 2, 3],
        [4, 5, 6],
        [5, 7, 6],
        [0, 4, 2],
        [2, 4, 6],
        [1, 3, 5],
        [3, 7, 5],
        [0, 1, 4],
        [1, 5, 4],
        [2, 6, 3],
        [3, 6, 7],
    ];
    let mesh = TriMesh::new("cube", positions, faces).unwrap();
    for f in 0..mesh.face_count() {
        let [a, b, c] = mesh.triangle(f);
        let outward = (b - a).cross(c - a).dot(a + b + c);
        assert!(outward > 0.0, "cube face {f} winds inwards");
    }
    mesh
}

fn reversed(mesh: &TriMesh, keep: impl Fn(usize) -> bool) -> TriMesh {
    let faces = (0..mesh.face_count())
        .filter(|&f| keep(f))
        .map(|f| {
            let [a, b, c] = mesh.faces()[f];
            [a, c, b]
        })
        .collect();
    TriMesh::new("reversed", mesh.positions().to_vec(), faces).unwrap()
}

fn options(size: usize) -> RenderOptions {
    RenderOptions {
        width: size,
        height: size,
        ..RenderOptions::default()
    }
}

fn ortho_front(half_height: f64) -> Camera {
    Camera::look_at(
        DVec3::new(0.0, 0.0, 5.0),
        DVec3::ZERO,
        DVec3::Y,
        Projection::Orthographic { half_height },
    )
    .unwrap()
}

fn gray() -> Coloring<'static> {
    Coloring::Uniform(SURFACE_COLOR)
}

#[test]
fn orthographic_cube_covers_exactly_its_projected_square() {
    // Half height 1 on 64 pixels: the unit cube's front is pixels 16..48 on both axes, edges on
    // pixel boundaries, so anti-aliasing leaves no partial pixel.
    let image = render(&cube(), gray(), &ortho_front(1.0), &options(64)).unwrap();
    assert_eq!(image.count_not(WHITE), 32 * 32);
    assert_ne!(image.pixel(16, 16), WHITE);
    assert_eq!(image.pixel(15, 16), WHITE);
    assert_ne!(image.pixel(47, 47), WHITE);
    assert_eq!(image.pixel(48, 47), WHITE);

    // Off the pixel grid: side 100 / 2.6 pixels; partly covered pixels lie along the perimeter.
    let image = render(&cube(), gray(), &ortho_front(1.3), &options(100)).unwrap();
    let side = 100.0 / 2.6;
    let covered = image.count_not(WHITE) as f64;
    assert!(
        (covered - side * side).abs() <= 4.0 * (side + 1.0),
        "{covered} pixels for a {side}-pixel square"
    );
    assert!(covered >= (side.floor() - 1.0).powi(2));
}

#[test]
fn framed_front_view_fills_the_image_with_the_cube() {
    for lens in [
        Lens::Orthographic,
        Lens::Perspective {
            fov_y_degrees: 30.0,
        },
    ] {
        let camera = Camera::frame(
            &cube().bounding_box(),
            View::Front,
            Orientation::Y_UP,
            lens,
            1.0,
            0.0,
        )
        .unwrap();
        let image = render(&cube(), gray(), &camera, &options(40)).unwrap();
        // Orthographic: the front face is the whole image. Perspective: the near face is fitted
        // to the image, and the far face projects inside it.
        assert_eq!(image.count_not(WHITE), 40 * 40, "{lens:?}");
    }
}

#[test]
fn tetrahedron_from_above_covers_its_base_triangle() {
    // Base in y = 0 with area 1/2 · 1.6 · 1.2 = 0.96, apex above the base; top view, half height
    // 1 on 200 pixels: 100 pixels per unit, so the silhouette is 9600 pixels.
    let tet = TriMesh::new(
        "tetrahedron",
        vec![
            DVec3::new(-0.8, 0.0, 0.6),
            DVec3::new(0.8, 0.0, 0.6),
            DVec3::new(0.0, 0.0, -0.6),
            DVec3::new(0.0, 0.9, 0.2),
        ],
        vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [2, 0, 3]],
    )
    .unwrap();
    let camera = Camera::look_at(
        DVec3::new(0.0, 5.0, 0.0),
        DVec3::ZERO,
        DVec3::NEG_Z,
        Projection::Orthographic { half_height: 1.0 },
    )
    .unwrap();
    let image = render(&tet, gray(), &camera, &options(200)).unwrap();
    let covered = image.count_not(WHITE) as f64;
    let perimeter = 100.0 * (1.6 + 2.0 * 1.0);
    assert!((covered - 9600.0).abs() <= perimeter, "{covered} pixels");
    // Every visible face is front-facing: no back-face tint anywhere.
    assert!(!has_back_tint(&image));
}

/// Two overlapping triangles, red at z = `red_z` and green at z = `green_z`, the red one first.
fn two_triangles(red_z: f64, green_z: f64) -> (TriMesh, Vec<[u8; 3]>) {
    let tri = |z: f64| {
        [
            DVec3::new(-1.0, -1.0, z),
            DVec3::new(1.0, -1.0, z),
            DVec3::new(0.0, 1.0, z),
        ]
    };
    let positions = [tri(red_z), tri(green_z)].concat();
    let mesh = TriMesh::new("two", positions, vec![[0, 1, 2], [3, 4, 5]]).unwrap();
    let colors = [[230, 20, 20]; 3]
        .into_iter()
        .chain([[20, 230, 20]; 3])
        .collect();
    (mesh, colors)
}

#[test]
fn near_triangle_hides_far_one() {
    let perspective = Camera::look_at(
        DVec3::new(0.0, 0.0, 6.0),
        DVec3::ZERO,
        DVec3::Y,
        Projection::Perspective {
            fov_y: 40f64.to_radians(),
            near: 0.1,
        },
    )
    .unwrap();
    for camera in [ortho_front(1.5), perspective] {
        // The near one drawn first and last: face order must not matter.
        for (red_z, green_z, red_wins) in [(0.5, -0.5, true), (-0.5, 0.5, false)] {
            let (mesh, colors) = two_triangles(red_z, green_z);
            let image = render(&mesh, Coloring::PerVertex(&colors), &camera, &options(48)).unwrap();
            let [r, g, _, _] = image.pixel(24, 24);
            assert_eq!(r > g, red_wins, "centre pixel {:?}", image.pixel(24, 24));
        }
    }
}

fn has_back_tint(image: &Image) -> bool {
    image
        .as_rgba()
        .chunks_exact(4)
        .any(|p| p[0] as i32 > p[2] as i32 + 60)
}

#[test]
fn inside_out_and_open_meshes_show_the_back_face_tint() {
    assert!(BACK_FACE_COLOR[0] > BACK_FACE_COLOR[2] + 100);
    let camera = ortho_front(1.0);
    let outside = render(&cube(), gray(), &camera, &options(32)).unwrap();
    assert!(!has_back_tint(&outside));
    let [r, _, b, _] = outside.pixel(16, 16);
    assert!(b > r, "front faces keep the surface colour");

    let inside_out = reversed(&cube(), |_| true);
    let image = render(&inside_out, gray(), &camera, &options(32)).unwrap();
    let [r, _, b, _] = image.pixel(16, 16);
    assert!(r > b + 60, "inside-out centre {:?}", image.pixel(16, 16));

    // Without its +z faces (2 and 3) the cube is open towards the camera: the inside of the far
    // wall, a back face, shows through the hole.
    let faces: Vec<[u32; 3]> = cube()
        .faces()
        .iter()
        .enumerate()
        .filter(|&(f, _)| f != 2 && f != 3)
        .map(|(_, &t)| t)
        .collect();
    let open = TriMesh::new("open box", cube().positions().to_vec(), faces).unwrap();
    let image = render(&open, gray(), &camera, &options(32)).unwrap();
    let [r, _, b, _] = image.pixel(16, 16);
    assert!(r > b + 60, "open box centre {:?}", image.pixel(16, 16));
}

#[test]
fn wireframe_draws_dark_edges() {
    let mesh = torus(24, 12, 1.0, 0.4, 0.0, 1).unwrap();
    let camera = Camera::frame(
        &mesh.bounding_box(),
        View::ThreeQuarter,
        Orientation::Z_UP,
        Lens::Orthographic,
        1.0,
        0.05,
    )
    .unwrap();
    let dark = |image: &Image| {
        image
            .as_rgba()
            .chunks_exact(4)
            .filter(|p| p[0] < 80 && p[1] < 80)
            .count()
    };
    let plain = render(&mesh, gray(), &camera, &options(96)).unwrap();
    let wired = render(
        &mesh,
        gray(),
        &camera,
        &RenderOptions {
            wireframe: Some(Wireframe::default()),
            ..options(96)
        },
    )
    .unwrap();
    assert!(
        dark(&wired) > dark(&plain) + 200,
        "{} vs {}",
        dark(&wired),
        dark(&plain)
    );
    assert_eq!(plain.count_not(WHITE), wired.count_not(WHITE));
}

#[test]
fn render_is_deterministic_across_runs_and_thread_counts() {
    let mesh = torus(32, 16, 1.0, 0.35, 0.1, 7).unwrap();
    let scalars: Vec<f64> = mesh.positions().iter().map(|p| p.z).collect();
    let rows = [vec![
        Panel::new(&mesh, View::Front).with_label("front"),
        Panel::new(&mesh, View::ThreeQuarter).with_scalars(&scalars, None),
    ]];
    let options = GridOptions {
        render: RenderOptions {
            wireframe: Some(Wireframe::default()),
            ..options(80)
        },
        lens: Lens::Perspective {
            fov_y_degrees: 35.0,
        },
        framing: Framing::PerRow,
        ..GridOptions::default()
    };
    let on = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| render_grid(&rows, &options).unwrap())
    };
    let (one, three, again) = (on(1), on(3), on(3));
    assert_eq!(one, three);
    assert_eq!(three, again);

    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.png"), dir.path().join("b.png"));
    write_png(&a, &one).unwrap();
    write_png(&b, &again).unwrap();
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
}

#[test]
fn png_round_trip_keeps_size_and_pixels() {
    let image = render_views(
        &cube(),
        SURFACE_COLOR,
        &[View::Front, View::ThreeQuarter, View::Top],
        &GridOptions {
            render: options(40),
            ..GridOptions::default()
        },
    )
    .unwrap();
    assert_eq!((image.width(), image.height()), (4 + 3 * 44, 4 + 44));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("views.png");
    write_png(&path, &image).unwrap();
    let back = read_png(&path).unwrap();
    assert_eq!(
        (back.width(), back.height()),
        (image.width(), image.height())
    );
    assert_eq!(back, image);
}

#[test]
fn errors_name_the_file_and_the_mesh() {
    let missing = std::path::Path::new("/nonexistent/dir/x.png");
    let image = Image::filled(2, 2, WHITE).unwrap();
    let err = write_png(missing, &image).unwrap_err();
    assert!(matches!(err, RenderError::Io { .. }));
    assert!(err.to_string().contains("/nonexistent/dir/x.png"), "{err}");

    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.png");
    std::fs::write(&junk, b"not a png").unwrap();
    let err = read_png(&junk).unwrap_err();
    assert!(matches!(err, RenderError::Decode { .. }));
    assert!(err.to_string().contains("junk.png"), "{err}");

    let mesh = cube();
    let short = [0.0; 3];
    let rows = [vec![
        Panel::new(&mesh, View::Front).with_scalars(&short, None),
    ]];
    let err = render_grid(&rows, &GridOptions::default()).unwrap_err();
    assert!(matches!(
        err,
        RenderError::VertexCountMismatch {
            expected: 8,
            got: 3,
            ..
        }
    ));
    assert!(err.to_string().contains("cube"), "{err}");

    let bad = RenderOptions {
        supersample: 0,
        ..options(8)
    };
    assert!(render(&mesh, gray(), &ortho_front(1.0), &bad).is_err());
    assert!(render_grid(&[], &GridOptions::default()).is_err());
}
