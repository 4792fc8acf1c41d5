//! ROS map_server maps as worlds: small maps written here, their cells, rectangles and
//! errors.

use std::path::{Path, PathBuf};

use sim2d::import::{MapOptions, Unknown, import_ros_map, rectangles};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sim2d-map-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A 12 x 9 map: a wall round the edge (black, 0), free inside (white, 254), a 2 x 2 block of
/// unknown (205) and a black pillar.
fn pixels() -> (usize, usize, Vec<u8>) {
    let (w, h) = (12, 9);
    let mut p = vec![254u8; w * h];
    for y in 0..h {
        for x in 0..w {
            if x == 0 || y == 0 || x == w - 1 || y == h - 1 {
                p[y * w + x] = 0;
            }
        }
    }
    for (x, y) in [(3, 2), (4, 2), (3, 3), (4, 3)] {
        p[y * w + x] = 205;
    }
    p[6 * w + 8] = 0;
    (w, h, p)
}

fn write_map(dir: &Path, ascii: bool, yaml_extra: &str) -> PathBuf {
    let (w, h, p) = pixels();
    let image = if ascii {
        let mut t = format!("P2\n# a test map\n{w} {h}\n255\n");
        for row in p.chunks(w) {
            let line: Vec<String> = row.iter().map(u8::to_string).collect();
            t += &line.join(" ");
            t += "\n";
        }
        t.into_bytes()
    } else {
        let mut b = format!("P5\n{w} {h}\n255\n").into_bytes();
        b.extend(&p);
        b
    };
    let name = if ascii { "map-p2.pgm" } else { "map-p5.pgm" };
    std::fs::write(dir.join(name), image).unwrap();
    let yaml = dir.join(if ascii { "p2.yaml" } else { "p5.yaml" });
    std::fs::write(
        &yaml,
        format!(
            "image: {name}\nresolution: 0.25\norigin: [-1.0, -0.5, 0.0]\nnegate: 0\n\
             occupied_thresh: 0.65\nfree_thresh: 0.196\n{yaml_extra}"
        ),
    )
    .unwrap();
    yaml
}

#[test]
fn a_map_becomes_a_valid_world_whose_boxes_cover_its_obstacle_cells() {
    let d = scratch("valid");
    let m = import_ros_map(&write_map(&d, true, ""), &MapOptions::default()).unwrap();
    // Edge: 2 * 12 + 2 * 7 = 38 cells; unknown block 4 (obstacles by default); pillar 1.
    assert_eq!(m.cells, (12, 9));
    assert_eq!(m.obstacle_cells, 43);
    let area: f64 = m.spec.boxes.iter().map(|b| b.length * b.thickness).sum();
    assert!((area - 43.0 * 0.25 * 0.25).abs() < 1e-9, "area {area}");
    assert!(
        m.spec.boxes.len() < 43,
        "merged: {} boxes",
        m.spec.boxes.len()
    );
    let world = sim2d::World::from_spec(m.spec.clone(), "p2.yaml").unwrap();
    let mut env = sim2d::Env::new(world, sim2d::EnvParams::default()).unwrap();
    let mut obs = vec![0.0; env.observation_dim()];
    env.reset_into(Some(0), &mut obs);
    assert!(obs.iter().all(|&r| r > 0.0 && r < 3.0), "{obs:?}");
    // The spawn is inside, in free space, within the walls: x in (-1, 2), y in (-0.5, 1.75).
    let s = m.spec.spawn.unwrap();
    assert!(
        s.x > -0.75 && s.x < 1.75 && s.y > -0.25 && s.y < 1.5,
        "{s:?}"
    );

    // P5 gives the same world; unknown cells free gives 4 fewer obstacle cells.
    let p5 = import_ros_map(&write_map(&d, false, ""), &MapOptions::default()).unwrap();
    assert_eq!(p5.spec.boxes, m.spec.boxes);
    let free = MapOptions {
        unknown: Unknown::Free,
        ..MapOptions::default()
    };
    assert_eq!(
        import_ros_map(&write_map(&d, true, ""), &free)
            .unwrap()
            .obstacle_cells,
        39
    );
    // Scale 2 doubles every length; a given spawn is kept.
    let big = MapOptions {
        scale: Some(2.0),
        spawn: Some((0.5, 0.5, 1.0)),
        ..MapOptions::default()
    };
    let b = import_ros_map(&write_map(&d, true, ""), &big).unwrap();
    assert_eq!(b.resolution, 0.5);
    assert_eq!(b.spec.spawn.unwrap().yaw, 1.0);
    assert!((b.spec.boxes[0].length - 2.0 * m.spec.boxes[0].length).abs() < 1e-12);
}

#[test]
fn rectangles_cover_every_blocked_cell_once() {
    let (w, h) = (17, 13);
    let mut state = 12345u64;
    let blocked: Vec<bool> = (0..w * h)
        .map(|_| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33).is_multiple_of(3)
        })
        .collect();
    let mut seen = vec![0u8; w * h];
    for (x0, x1, y0, y1) in rectangles(&blocked, w, h) {
        for y in y0..y1 {
            for x in x0..x1 {
                seen[y * w + x] += 1;
            }
        }
    }
    for i in 0..w * h {
        assert_eq!(seen[i], u8::from(blocked[i]), "cell {i}");
    }
}

#[test]
fn bad_maps_name_the_file_and_the_field() {
    let d = scratch("bad");
    let base = write_map(&d, true, "");
    let text = std::fs::read_to_string(&base).unwrap();
    let cases = [
        ("resolution", text.replace("resolution: 0.25\n", "")),
        ("resolution: must be > 0", text.replace("0.25", "-0.25")),
        (
            "free_thresh and occupied_thresh",
            text.replace("0.196", "0.9"),
        ),
        ("origin", text.replace("[-1.0, -0.5, 0.0]", "[1.0]")),
        ("mode", text.clone() + "mode: raw\n"),
        ("negate", text.replace("negate: 0", "negate: 7")),
        ("image", text.replace("image: map-p2.pgm", "image: [1, 2]")),
        ("expected a YAML mapping", "- just\n- a list\n".into()),
    ];
    for (want, yaml) in cases {
        let path = d.join("bad.yaml");
        std::fs::write(&path, yaml).unwrap();
        let e = import_ros_map(&path, &MapOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("bad.yaml") && e.contains(want), "{want}: {e}");
    }
    // A truncated image, a missing one, and a header claiming a huge image.
    let p5 = write_map(&d, false, "");
    let pgm = d.join("map-p5.pgm");
    let bytes = std::fs::read(&pgm).unwrap();
    std::fs::write(&pgm, &bytes[..bytes.len() / 2]).unwrap();
    let e = import_ros_map(&p5, &MapOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("map-p5.pgm"), "{e}");
    std::fs::write(&pgm, b"P5\n200000 200000\n255\n").unwrap();
    let e = import_ros_map(&p5, &MapOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("map-p5.pgm") && e.contains("cells"), "{e}");
    std::fs::remove_file(&pgm).unwrap();
    let e = import_ros_map(&p5, &MapOptions::default()).unwrap_err();
    assert!(
        matches!(e, sim2d::Error::Io { .. }) && e.to_string().contains("map-p5.pgm"),
        "{e}"
    );
    let bad_scale = MapOptions {
        scale: Some(-1.0),
        ..MapOptions::default()
    };
    let e = import_ros_map(&base, &bad_scale).unwrap_err().to_string();
    assert!(e.contains("scale"), "{e}");
}
