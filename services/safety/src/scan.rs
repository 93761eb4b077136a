//! One LaserScan judged against the fields.

use agv_ipc_types::{LASER_MAX_BEAMS, LaserScan};

use crate::field::{Fields, Mount, Point};

/// One beam of a scan, with its point in the vehicle frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Beam {
    /// Index in the scan.
    pub index: u32,
    /// Range, m (scanner frame).
    pub range_m: f64,
    /// Angle, rad (scanner frame).
    pub angle_rad: f64,
    /// The echo's point in the vehicle frame, m.
    pub point: Point,
}

/// What one scan showed.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Judgement {
    /// The closest valid beam in the protective field.
    pub protective: Option<Beam>,
    /// The closest valid beam in the warning field (outside the protective field).
    pub warning: Option<Beam>,
    /// True when a valid beam lies in the field a stop is released on.
    pub in_release: bool,
    /// The closest valid beam of the whole scan.
    pub closest: Option<Beam>,
    /// Valid beams in the protective field.
    pub beams_in_protective: u16,
    /// Valid beams in the warning field, outside the protective field.
    pub beams_in_warning: u16,
    /// Valid beams of the scan.
    pub valid: u32,
}

/// The per-beam directions the last scans had, kept so that a scan costs no trigonometry:
/// they are computed again only when the scan's geometry (first angle, step, count) or the
/// mount changes.
#[derive(Clone)]
pub struct Evaluator {
    mount: Mount,
    key: Option<(u64, u64, u32)>,
    dirs: [(f64, f64); LASER_MAX_BEAMS],
}

impl core::fmt::Debug for Evaluator {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Evaluator")
            .field("mount", &self.mount)
            .field("key", &self.key)
            .finish()
    }
}

/// True for a beam the field judges: a finite range above 0, within the scan's valid
/// range (`range_min_m`, `range_max_m`; a bound of 0 or less is not applied).
pub fn valid_range(r: f32, scan: &LaserScan) -> bool {
    r.is_finite()
        && r > 0.0
        && !(scan.range_min_m > 0.0 && r < scan.range_min_m)
        && !(scan.range_max_m > 0.0 && r > scan.range_max_m)
}

impl Evaluator {
    /// An evaluator for a scanner at `mount`.
    pub fn new(mount: Mount) -> Self {
        Self {
            mount,
            key: None,
            dirs: [(0.0, 0.0); LASER_MAX_BEAMS],
        }
    }

    fn prepare(&mut self, scan: &LaserScan, n: usize) {
        let key = (
            scan.start_angle_rad.to_bits(),
            scan.angle_step_rad.to_bits(),
            n as u32,
        );
        if self.key == Some(key) {
            return;
        }
        for (i, d) in self.dirs[..n].iter_mut().enumerate() {
            let a = scan.angle(i) + self.mount.yaw_rad;
            let (s, c) = a.sin_cos();
            *d = (c, s);
        }
        self.key = Some(key);
    }

    /// Judges `scan` against `fields`. Beams with range 0 (no echo), not finite, or outside
    /// the scan's valid range are ignored. Allocates nothing.
    pub fn evaluate(&mut self, scan: &LaserScan, fields: &Fields) -> Judgement {
        let ranges = scan.ranges();
        let n = ranges.len();
        let mut j = Judgement::default();
        let angles_ok = scan.start_angle_rad.is_finite() && scan.angle_step_rad.is_finite();
        if !angles_ok {
            return j;
        }
        self.prepare(scan, n);
        let reach = fields.reach_m;
        for (i, (&r, &(c, s))) in ranges.iter().zip(self.dirs[..n].iter()).enumerate() {
            if !valid_range(r, scan) {
                continue;
            }
            j.valid += 1;
            let r = f64::from(r);
            let beam = || Beam {
                index: i as u32,
                range_m: r,
                angle_rad: scan.angle(i),
                point: Point {
                    x: self.mount.x_m + r * c,
                    y: self.mount.y_m + r * s,
                },
            };
            if j.closest.is_none_or(|b| r < b.range_m) {
                j.closest = Some(beam());
            }
            if r > reach {
                continue;
            }
            let b = beam();
            if fields.in_protective(b.point) {
                j.beams_in_protective = j.beams_in_protective.saturating_add(1);
                if j.protective.is_none_or(|p| r < p.range_m) {
                    j.protective = Some(b);
                }
            } else if fields.warning.contains(b.point) {
                j.beams_in_warning = j.beams_in_warning.saturating_add(1);
                if j.warning.is_none_or(|p| r < p.range_m) {
                    j.warning = Some(b);
                }
            }
            if !j.in_release && fields.in_release(b.point) {
                j.in_release = true;
            }
        }
        j
    }
}
