//! The given map round-trips through the ROS map_server files.

use std::path::PathBuf;

use agv_sim::export::{Cell, Layer, OccupancyGrid, export_map};
use agv_sim::{ExportError, Vec2};

use crate::paper_hall;

fn temp_dir(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("agv-sim-test-{}-{name}", std::process::id()))
}

/// A parsed P5 PGM: width, height, pixels row by row from the top.
fn read_pgm(bytes: &[u8]) -> (usize, usize, Vec<u8>) {
    let mut fields = Vec::new();
    let mut i = 0;
    while fields.len() < 4 {
        while bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        let start = i;
        while !bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        fields.push(String::from_utf8(bytes[start..i].to_vec()).unwrap());
    }
    i += 1; // the single whitespace after the maximum value
    assert_eq!(fields[0], "P5");
    assert_eq!(fields[3], "255");
    let (w, h): (usize, usize) = (fields[1].parse().unwrap(), fields[2].parse().unwrap());
    let pixels = bytes[i..].to_vec();
    assert_eq!(pixels.len(), w * h);
    (w, h, pixels)
}

fn yaml_value<'a>(yaml: &'a str, key: &str) -> &'a str {
    yaml.lines()
        .find_map(|l| l.strip_prefix(&format!("{key}: ")))
        .unwrap_or_else(|| panic!("no {key} in {yaml}"))
}

#[test]
fn map_round_trips_through_yaml_and_pgm() {
    let world = paper_hall();
    let dir = temp_dir("map");
    let (yaml_path, pgm_path) = export_map(&world, 0.1, &dir, "paper-hall").unwrap();
    assert_eq!(yaml_path, dir.join("paper-hall.yaml"));
    assert_eq!(pgm_path, dir.join("paper-hall.pgm"));
    let yaml = std::fs::read_to_string(&yaml_path).unwrap();
    assert_eq!(yaml_value(&yaml, "image"), "paper-hall.pgm");
    assert_eq!(yaml_value(&yaml, "mode"), "trinary");
    assert_eq!(yaml_value(&yaml, "resolution"), "0.1");
    assert_eq!(yaml_value(&yaml, "negate"), "0");
    assert_eq!(yaml_value(&yaml, "occupied_thresh"), "0.65");
    assert_eq!(yaml_value(&yaml, "free_thresh"), "0.196");
    let origin: Vec<f64> = yaml_value(&yaml, "origin")
        .trim_matches(|c| c == '[' || c == ']')
        .split(',')
        .map(|s| s.trim().parse().unwrap())
        .collect();
    assert_eq!(origin.len(), 3);
    assert_eq!(origin[2], 0.0);

    let (w, h, px) = read_pgm(&std::fs::read(&pgm_path).unwrap());
    let res = 0.1;
    // The pixel of a world point: row 0 is the top (largest y).
    let pixel = |x: f64, y: f64| {
        let col = ((x - origin[0]) / res).floor() as usize;
        let row_from_bottom = ((y - origin[1]) / res).floor() as usize;
        px[(h - 1 - row_from_bottom) * w + col]
    };
    assert_eq!(pixel(5.0, 2.1), 0, "north wall");
    assert_eq!(pixel(5.0, -6.1), 0, "south wall");
    assert_eq!(pixel(-0.1, -2.0), 0, "west wall");
    assert_eq!(pixel(4.5, -4.2), 0, "the known crate");
    assert_eq!(pixel(8.6, -4.6), 0, "the known barrel");
    assert_eq!(pixel(1.0, 0.8), 0, "a known pole");
    assert_eq!(pixel(2.0, -2.0), 254, "free floor");
    assert_eq!(
        pixel(4.5, -2.0),
        254,
        "the unknown obstacle is not in the given map"
    );
    assert_eq!(pixel(5.0, 2.3), 205, "outside the hall");
    assert_eq!(pixel(10.3, -2.0), 205, "outside the hall");
    // Row order: the top row holds the margin above the north wall, the wall is near the
    // top and the south wall near the bottom.
    let north_row = h - 1 - ((2.1 - origin[1]) / res).floor() as usize;
    let south_row = h - 1 - ((-6.1 - origin[1]) / res).floor() as usize;
    assert!(
        north_row < 5 && south_row > h - 6,
        "{north_row} {south_row} of {h}"
    );
    assert!(px[..w].iter().all(|&p| p == 205));
    assert!(px.iter().all(|&p| p == 0 || p == 254 || p == 205));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn grid_layers_align_and_conservative_cells() {
    let world = paper_hall();
    let known = OccupancyGrid::rasterise(&world, 0.4, Layer::Known).unwrap();
    let unknown = OccupancyGrid::rasterise(&world, 0.4, Layer::Unknown).unwrap();
    assert_eq!(
        (known.origin, known.width, known.height),
        (unknown.origin, unknown.width, unknown.height)
    );
    // A pole of radius 5 cm occupies its cell however small.
    let (c, r) = known.cell_of(Vec2::new(1.0, 0.8)).unwrap();
    assert_eq!(known.get(c, r), Some(Cell::Occupied));
    // The unknown obstacle, and only it, in the unknown layer.
    let (c, r) = unknown.cell_of(Vec2::new(4.5, -2.0)).unwrap();
    assert_eq!(unknown.get(c, r), Some(Cell::Occupied));
    assert_eq!(known.get(c, r), Some(Cell::Free));
    // A wall face on a cell border does not claim the neighbour: the hall's interior starts
    // at x = 0, a multiple of 0.4.
    let (c, r) = known.cell_of(Vec2::new(0.2, -2.0)).unwrap();
    assert_eq!(known.get(c, r), Some(Cell::Free));
    assert_eq!(known.get(c - 1, r), Some(Cell::Occupied));
}

#[test]
fn bad_export_arguments_are_refused() {
    let world = paper_hall();
    let dir = temp_dir("bad");
    assert!(matches!(
        export_map(&world, 0.0, &dir, "m"),
        Err(ExportError::InvalidResolution { .. })
    ));
    assert!(matches!(
        export_map(&world, f64::NAN, &dir, "m"),
        Err(ExportError::InvalidResolution { .. })
    ));
    assert!(matches!(
        export_map(&world, 0.1, &dir, "a/b"),
        Err(ExportError::InvalidName { .. })
    ));
    assert!(matches!(
        export_map(
            &world,
            0.1,
            std::path::Path::new("/proc/agv-sim-cannot"),
            "m"
        ),
        Err(ExportError::Io { .. })
    ));
}
