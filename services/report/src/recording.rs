//! A recorded run: every sample of every topic, in receive order, with its receive time.
//!
//! The recorder loop (a thin process loop elsewhere) subscribes to every topic and hands each
//! sample it takes to [`Recording::push`] (or the typed `push_<topic>` methods) together with
//! the time it took it (`CLOCK_MONOTONIC`, ns). can-driver's receipts of the wheel commands
//! come as a separate series ([`Recording::push_command_receipt`]).
//!
//! # Memory
//!
//! Small samples (ground truth and the walkers' truth, odometry, poses, NAV200, goals,
//! commands, drive status, the protective field's state) are kept as they are. The large ones are kept *trimmed*, without the unused capacity of their
//! fixed arrays, and can be expanded back into the shared-memory sample (entries past `count`
//! zero, padding zero), so nothing a reader may look at is lost:
//!
//! | topic | sample | kept | 3-minute run |
//! |---|---|---|---|
//! | laser scans, 25 Hz | 6560 B | header and scalars + `count` ranges and intensities (541 beams: 3.3 kB) | 4500 scans, about 15 MB |
//! | landmark maps, 25 Hz | 14368 B | header and scalars + `count` landmarks (56 B each) | 4500 maps x 12 landmarks, about 3.5 MB |
//! | paths, per (re)plan | 32832 B | header and scalars + `count` points (16 B each) | small |
//! | occupancy grids | 65592 B | header and geometry + cells run-length encoded | a few hundred bytes each for the paper's hall |
//!
//! For long runs [`Recording::with_scan_stride`] keeps the beams of only every n-th scan; the
//! other scans keep their header and scalars (the report only needs the scans' `origin_ns`).

use agv_ipc_types::{
    DriveStatus, GRID_MAX_CELLS, Goal, Header, LASER_MAX_BEAMS, Landmark, LandmarkMap, LaserScan,
    MAP_MAX_LANDMARKS, NavPose, OccupancyGrid, PATH_MAX_POINTS, Path, PathPoint, PoseEstimate,
    SafetyField, WheelCommand, WheelOdometry, rig::GroundTruth, rig::WalkerTruth,
};

/// One sample as received, with its receive time and its place in the receive order.
#[derive(Debug, Clone, PartialEq)]
pub struct Stamped<T> {
    /// When the recorder took the sample, `CLOCK_MONOTONIC` ns.
    pub recv_ns: u64,
    /// Position of the sample in the receive order of the whole recording (0, 1, 2, ...
    /// across all topics).
    pub order: u64,
    /// The sample (trimmed for the large types, see the [module documentation](self)).
    pub sample: T,
}

/// A [`LaserScan`] without the unused capacity of its arrays.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanRecord {
    /// Common header.
    pub header: Header,
    /// Scan counter of the device.
    pub scan_counter: u32,
    /// Telegram counter of the device.
    pub telegram_counter: u32,
    /// Device time of the scan, µs.
    pub device_time_us: u32,
    /// Device time at transmission, µs.
    pub transmit_time_us: u32,
    /// Angle of the first beam in rad.
    pub start_angle_rad: f64,
    /// Angle between consecutive beams in rad.
    pub angle_step_rad: f64,
    /// Time of one revolution in s.
    pub scan_period_s: f32,
    /// Smallest valid range in m.
    pub range_min_m: f32,
    /// Largest valid range in m.
    pub range_max_m: f32,
    /// `count` of the sample as received.
    pub count: u32,
    /// The valid ranges (empty when the beams were not kept, see [`ScanRecord::beams_kept`]).
    pub ranges: Vec<f32>,
    /// The valid intensities (empty when the beams were not kept).
    pub intensities: Vec<u16>,
    /// False when [`Recording::with_scan_stride`] dropped this scan's beams.
    pub beams_kept: bool,
}

impl ScanRecord {
    fn new(scan: &LaserScan, keep_beams: bool) -> Self {
        ScanRecord {
            header: scan.header,
            scan_counter: scan.scan_counter,
            telegram_counter: scan.telegram_counter,
            device_time_us: scan.device_time_us,
            transmit_time_us: scan.transmit_time_us,
            start_angle_rad: scan.start_angle_rad,
            angle_step_rad: scan.angle_step_rad,
            scan_period_s: scan.scan_period_s,
            range_min_m: scan.range_min_m,
            range_max_m: scan.range_max_m,
            count: scan.count,
            ranges: if keep_beams {
                scan.ranges().to_vec()
            } else {
                Vec::new()
            },
            intensities: if keep_beams {
                scan.intensities().to_vec()
            } else {
                Vec::new()
            },
            beams_kept: keep_beams,
        }
    }

    /// The shared-memory sample again (boxed: 6.5 kB). A scan whose beams were dropped comes
    /// back with `count` 0.
    pub fn expand(&self) -> Box<LaserScan> {
        let mut s = Box::<LaserScan>::default();
        s.header = self.header;
        s.scan_counter = self.scan_counter;
        s.telegram_counter = self.telegram_counter;
        s.device_time_us = self.device_time_us;
        s.transmit_time_us = self.transmit_time_us;
        s.start_angle_rad = self.start_angle_rad;
        s.angle_step_rad = self.angle_step_rad;
        s.scan_period_s = self.scan_period_s;
        s.range_min_m = self.range_min_m;
        s.range_max_m = self.range_max_m;
        let n = self.ranges.len().min(LASER_MAX_BEAMS);
        s.ranges[..n].copy_from_slice(&self.ranges[..n]);
        let m = self.intensities.len().min(LASER_MAX_BEAMS);
        s.intensities[..m].copy_from_slice(&self.intensities[..m]);
        s.count = if self.beams_kept { self.count } else { 0 };
        s
    }
}

/// A [`LandmarkMap`] without the unused capacity of its array.
#[derive(Debug, Clone, PartialEq)]
pub struct MapRecord {
    /// Common header.
    pub header: Header,
    /// `count` of the sample as received.
    pub count: u32,
    /// Observations of the scan associated with a landmark.
    pub associated: u16,
    /// Observations of the scan that started a new landmark.
    pub added: u16,
    /// The valid landmarks.
    pub landmarks: Vec<Landmark>,
}

impl MapRecord {
    fn new(map: &LandmarkMap) -> Self {
        MapRecord {
            header: map.header,
            count: map.count,
            associated: map.associated,
            added: map.added,
            landmarks: map.landmarks().to_vec(),
        }
    }

    /// The shared-memory sample again (boxed: 14 kB).
    pub fn expand(&self) -> Box<LandmarkMap> {
        let mut m = Box::<LandmarkMap>::default();
        m.header = self.header;
        m.count = self.count;
        m.associated = self.associated;
        m.added = self.added;
        let n = self.landmarks.len().min(MAP_MAX_LANDMARKS);
        m.landmarks[..n].copy_from_slice(&self.landmarks[..n]);
        m
    }
}

/// A [`Path`] without the unused capacity of its array.
#[derive(Debug, Clone, PartialEq)]
pub struct PathRecord {
    /// Common header; `origin_ns` is the sample that caused the (re)plan.
    pub header: Header,
    /// Identity of this plan.
    pub plan_id: u32,
    /// Goal this plan leads to.
    pub goal_id: u32,
    /// Cost of the path in m.
    pub cost_m: f64,
    /// Vertex expansions the search needed.
    pub expansions: u64,
    /// `count` of the sample as received.
    pub count: u32,
    /// [`agv_ipc_types::PathStatus`] code.
    pub status: u8,
    /// Goal heading in rad.
    pub goal_theta: f64,
    /// The valid points, from the vehicle to the goal.
    pub points: Vec<PathPoint>,
}

impl PathRecord {
    fn new(path: &Path) -> Self {
        PathRecord {
            header: path.header,
            plan_id: path.plan_id,
            goal_id: path.goal_id,
            cost_m: path.cost_m,
            expansions: path.expansions,
            count: path.count,
            status: path.status,
            goal_theta: path.goal_theta,
            points: path.points().to_vec(),
        }
    }

    /// The shared-memory sample again (boxed: 32 kB).
    pub fn expand(&self) -> Box<Path> {
        let mut p = Box::<Path>::default();
        p.header = self.header;
        p.plan_id = self.plan_id;
        p.goal_id = self.goal_id;
        p.cost_m = self.cost_m;
        p.expansions = self.expansions;
        p.count = self.count;
        p.status = self.status;
        p.goal_theta = self.goal_theta;
        let n = self.points.len().min(PATH_MAX_POINTS);
        p.points[..n].copy_from_slice(&self.points[..n]);
        p
    }
}

/// An [`OccupancyGrid`] with its cells run-length encoded.
#[derive(Debug, Clone, PartialEq)]
pub struct GridRecord {
    /// Common header.
    pub header: Header,
    /// Cell edge in m.
    pub resolution_m: f64,
    /// World x of the grid's corner, m.
    pub origin_x: f64,
    /// World y of the grid's corner, m.
    pub origin_y: f64,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// The valid cells (`width * height`, clamped to the capacity) as runs of
    /// (value, length), row-major, row 0 first.
    pub runs: Vec<(u8, u32)>,
}

impl GridRecord {
    fn new(grid: &OccupancyGrid) -> Self {
        let mut runs: Vec<(u8, u32)> = Vec::new();
        for &c in grid.cells() {
            match runs.last_mut() {
                Some((v, n)) if *v == c => *n += 1,
                _ => runs.push((c, 1)),
            }
        }
        GridRecord {
            header: grid.header,
            resolution_m: grid.resolution_m,
            origin_x: grid.origin_x,
            origin_y: grid.origin_y,
            width: grid.width,
            height: grid.height,
            runs,
        }
    }

    /// The valid cells, decoded (`width * height` of them, clamped to the capacity).
    pub fn cells(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.cell_count());
        for &(v, n) in &self.runs {
            out.extend(std::iter::repeat_n(v, n as usize));
        }
        out
    }

    /// The values of the cells at `indices` (any order), without decoding the whole grid;
    /// [`agv_ipc_types::CELL_UNKNOWN`] for an index past the valid cells.
    pub fn cells_at(&self, indices: &[usize]) -> Vec<u8> {
        let mut order: Vec<usize> = (0..indices.len()).collect();
        order.sort_by_key(|&k| indices[k]);
        let mut out = vec![agv_ipc_types::CELL_UNKNOWN; indices.len()];
        let (mut run, mut run_start) = (0usize, 0usize);
        for k in order {
            let i = indices[k];
            while run < self.runs.len() && run_start + self.runs[run].1 as usize <= i {
                run_start += self.runs[run].1 as usize;
                run += 1;
            }
            if let Some(&(v, _)) = self.runs.get(run) {
                out[k] = v;
            }
        }
        out
    }

    /// `width * height`, clamped to the capacity.
    pub fn cell_count(&self) -> usize {
        (self.width as usize)
            .saturating_mul(self.height as usize)
            .min(GRID_MAX_CELLS)
    }

    /// True when `other` has the same geometry and cells (headers may differ).
    pub fn same_cells(&self, other: &GridRecord) -> bool {
        self.resolution_m == other.resolution_m
            && self.origin_x == other.origin_x
            && self.origin_y == other.origin_y
            && self.width == other.width
            && self.height == other.height
            && self.runs == other.runs
    }

    /// The shared-memory sample again (boxed: 65 kB).
    pub fn expand(&self) -> Box<OccupancyGrid> {
        let mut g = Box::<OccupancyGrid>::default();
        g.header = self.header;
        g.resolution_m = self.resolution_m;
        g.origin_x = self.origin_x;
        g.origin_y = self.origin_y;
        g.width = self.width;
        g.height = self.height;
        let cells = self.cells();
        let n = cells.len().min(GRID_MAX_CELLS);
        g.cells[..n].copy_from_slice(&cells[..n]);
        g
    }
}

/// can-driver's receipt of one wheel command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CommandReceiptRecord {
    /// The command's `header.origin_ns` (the odometry sample at the head of the chain).
    pub origin_ns: u64,
    /// When can-driver took the command, `CLOCK_MONOTONIC` ns.
    pub received_ns: u64,
    /// Position in the receive order of the whole recording.
    pub order: u64,
}

/// One received sample of any topic, borrowed (the recorder's loaned sample), for
/// [`Recording::push`].
#[derive(Debug, Clone, Copy)]
pub enum TopicSample<'a> {
    /// `agv/v1/ground_truth`.
    GroundTruth(&'a GroundTruth),
    /// `agv/v1/wheel_odometry`.
    WheelOdometry(&'a WheelOdometry),
    /// `agv/v1/pose_estimate`.
    PoseEstimate(&'a PoseEstimate),
    /// `agv/v1/nav_pose`.
    NavPose(&'a NavPose),
    /// `agv/v1/laser_scan`.
    LaserScan(&'a LaserScan),
    /// `agv/v1/landmark_map`.
    LandmarkMap(&'a LandmarkMap),
    /// `agv/v1/path`.
    Path(&'a Path),
    /// `agv/v1/goal`.
    Goal(&'a Goal),
    /// `agv/v1/wheel_command`.
    WheelCommand(&'a WheelCommand),
    /// `agv/v1/drive_status`.
    DriveStatus(&'a DriveStatus),
    /// `agv/v1/occupancy_grid`.
    OccupancyGrid(&'a OccupancyGrid),
    /// `agv/v1/safety_field`.
    SafetyField(&'a SafetyField),
    /// `agv/v1/walker_truth`.
    WalkerTruth(&'a WalkerTruth),
}

/// A recorded run. See the [module documentation](self).
#[derive(Debug, Clone, Default)]
pub struct Recording {
    next_order: u64,
    scan_stride: u32,
    scans_seen: u64,
    pub(crate) ground_truth: Vec<Stamped<GroundTruth>>,
    pub(crate) wheel_odometry: Vec<Stamped<WheelOdometry>>,
    pub(crate) pose_estimate: Vec<Stamped<PoseEstimate>>,
    pub(crate) nav_pose: Vec<Stamped<NavPose>>,
    pub(crate) laser_scan: Vec<Stamped<ScanRecord>>,
    pub(crate) landmark_map: Vec<Stamped<MapRecord>>,
    pub(crate) path: Vec<Stamped<PathRecord>>,
    pub(crate) goal: Vec<Stamped<Goal>>,
    pub(crate) wheel_command: Vec<Stamped<WheelCommand>>,
    pub(crate) drive_status: Vec<Stamped<DriveStatus>>,
    pub(crate) occupancy_grid: Vec<Stamped<GridRecord>>,
    pub(crate) safety_field: Vec<Stamped<SafetyField>>,
    pub(crate) walker_truth: Vec<Stamped<WalkerTruth>>,
    pub(crate) command_receipts: Vec<CommandReceiptRecord>,
}

impl Recording {
    /// An empty recording that keeps every scan's beams.
    pub fn new() -> Self {
        Self::default()
    }

    /// An empty recording that keeps the beams of every `stride`-th scan only (the first,
    /// then every `stride`-th after it); 0 and 1 keep all.
    pub fn with_scan_stride(stride: u32) -> Self {
        Recording {
            scan_stride: stride,
            ..Self::default()
        }
    }

    fn stamp<T>(&mut self, recv_ns: u64, sample: T) -> Stamped<T> {
        let order = self.next_order;
        self.next_order += 1;
        Stamped {
            recv_ns,
            order,
            sample,
        }
    }

    /// Records one sample of any topic, received at `recv_ns`.
    pub fn push(&mut self, recv_ns: u64, sample: TopicSample<'_>) {
        match sample {
            TopicSample::GroundTruth(s) => self.push_ground_truth(recv_ns, s),
            TopicSample::WheelOdometry(s) => self.push_wheel_odometry(recv_ns, s),
            TopicSample::PoseEstimate(s) => self.push_pose_estimate(recv_ns, s),
            TopicSample::NavPose(s) => self.push_nav_pose(recv_ns, s),
            TopicSample::LaserScan(s) => self.push_laser_scan(recv_ns, s),
            TopicSample::LandmarkMap(s) => self.push_landmark_map(recv_ns, s),
            TopicSample::Path(s) => self.push_path(recv_ns, s),
            TopicSample::Goal(s) => self.push_goal(recv_ns, s),
            TopicSample::WheelCommand(s) => self.push_wheel_command(recv_ns, s),
            TopicSample::DriveStatus(s) => self.push_drive_status(recv_ns, s),
            TopicSample::OccupancyGrid(s) => self.push_occupancy_grid(recv_ns, s),
            TopicSample::SafetyField(s) => self.push_safety_field(recv_ns, s),
            TopicSample::WalkerTruth(s) => self.push_walker_truth(recv_ns, s),
        }
    }

    /// Records a [`GroundTruth`].
    pub fn push_ground_truth(&mut self, recv_ns: u64, s: &GroundTruth) {
        let r = self.stamp(recv_ns, *s);
        self.ground_truth.push(r);
    }

    /// Records a [`WheelOdometry`].
    pub fn push_wheel_odometry(&mut self, recv_ns: u64, s: &WheelOdometry) {
        let r = self.stamp(recv_ns, *s);
        self.wheel_odometry.push(r);
    }

    /// Records a [`PoseEstimate`].
    pub fn push_pose_estimate(&mut self, recv_ns: u64, s: &PoseEstimate) {
        let r = self.stamp(recv_ns, *s);
        self.pose_estimate.push(r);
    }

    /// Records a [`NavPose`].
    pub fn push_nav_pose(&mut self, recv_ns: u64, s: &NavPose) {
        let r = self.stamp(recv_ns, *s);
        self.nav_pose.push(r);
    }

    /// Records a [`LaserScan`] (trimmed; beams dropped per [`Recording::with_scan_stride`]).
    pub fn push_laser_scan(&mut self, recv_ns: u64, s: &LaserScan) {
        let stride = u64::from(self.scan_stride.max(1));
        let keep = self.scans_seen.is_multiple_of(stride);
        self.scans_seen += 1;
        let r = self.stamp(recv_ns, ScanRecord::new(s, keep));
        self.laser_scan.push(r);
    }

    /// Records a [`LandmarkMap`] (trimmed).
    pub fn push_landmark_map(&mut self, recv_ns: u64, s: &LandmarkMap) {
        let r = self.stamp(recv_ns, MapRecord::new(s));
        self.landmark_map.push(r);
    }

    /// Records a [`Path`] (trimmed).
    pub fn push_path(&mut self, recv_ns: u64, s: &Path) {
        let r = self.stamp(recv_ns, PathRecord::new(s));
        self.path.push(r);
    }

    /// Records a [`Goal`].
    pub fn push_goal(&mut self, recv_ns: u64, s: &Goal) {
        let r = self.stamp(recv_ns, *s);
        self.goal.push(r);
    }

    /// Records a [`WheelCommand`].
    pub fn push_wheel_command(&mut self, recv_ns: u64, s: &WheelCommand) {
        let r = self.stamp(recv_ns, *s);
        self.wheel_command.push(r);
    }

    /// Records a [`DriveStatus`].
    pub fn push_drive_status(&mut self, recv_ns: u64, s: &DriveStatus) {
        let r = self.stamp(recv_ns, *s);
        self.drive_status.push(r);
    }

    /// Records an [`OccupancyGrid`] (run-length encoded).
    pub fn push_occupancy_grid(&mut self, recv_ns: u64, s: &OccupancyGrid) {
        let r = self.stamp(recv_ns, GridRecord::new(s));
        self.occupancy_grid.push(r);
    }

    /// Records a [`SafetyField`].
    pub fn push_safety_field(&mut self, recv_ns: u64, s: &SafetyField) {
        let r = self.stamp(recv_ns, *s);
        self.safety_field.push(r);
    }

    /// Records a [`WalkerTruth`].
    pub fn push_walker_truth(&mut self, recv_ns: u64, s: &WalkerTruth) {
        let r = self.stamp(recv_ns, *s);
        self.walker_truth.push(r);
    }

    /// Records can-driver's receipt of one wheel command: the command's `header.origin_ns`
    /// and the time can-driver took it (`CLOCK_MONOTONIC` ns).
    pub fn push_command_receipt(&mut self, origin_ns: u64, received_ns: u64) {
        let order = self.next_order;
        self.next_order += 1;
        self.command_receipts.push(CommandReceiptRecord {
            origin_ns,
            received_ns,
            order,
        });
    }

    // Accessors, in receive order per topic.

    /// `agv/v1/ground_truth`, in receive order.
    pub fn ground_truth(&self) -> &[Stamped<GroundTruth>] {
        &self.ground_truth
    }

    /// `agv/v1/wheel_odometry`, in receive order.
    pub fn wheel_odometry(&self) -> &[Stamped<WheelOdometry>] {
        &self.wheel_odometry
    }

    /// `agv/v1/pose_estimate`, in receive order.
    pub fn pose_estimate(&self) -> &[Stamped<PoseEstimate>] {
        &self.pose_estimate
    }

    /// `agv/v1/nav_pose`, in receive order.
    pub fn nav_pose(&self) -> &[Stamped<NavPose>] {
        &self.nav_pose
    }

    /// `agv/v1/laser_scan`, trimmed, in receive order.
    pub fn laser_scan(&self) -> &[Stamped<ScanRecord>] {
        &self.laser_scan
    }

    /// `agv/v1/landmark_map`, trimmed, in receive order.
    pub fn landmark_map(&self) -> &[Stamped<MapRecord>] {
        &self.landmark_map
    }

    /// `agv/v1/path`, trimmed, in receive order.
    pub fn path(&self) -> &[Stamped<PathRecord>] {
        &self.path
    }

    /// `agv/v1/goal`, in receive order.
    pub fn goal(&self) -> &[Stamped<Goal>] {
        &self.goal
    }

    /// `agv/v1/wheel_command`, in receive order.
    pub fn wheel_command(&self) -> &[Stamped<WheelCommand>] {
        &self.wheel_command
    }

    /// `agv/v1/drive_status`, in receive order.
    pub fn drive_status(&self) -> &[Stamped<DriveStatus>] {
        &self.drive_status
    }

    /// `agv/v1/occupancy_grid`, run-length encoded, in receive order.
    pub fn occupancy_grid(&self) -> &[Stamped<GridRecord>] {
        &self.occupancy_grid
    }

    /// `agv/v1/safety_field`, in receive order.
    pub fn safety_field(&self) -> &[Stamped<SafetyField>] {
        &self.safety_field
    }

    /// `agv/v1/walker_truth`, in receive order.
    pub fn walker_truth(&self) -> &[Stamped<WalkerTruth>] {
        &self.walker_truth
    }

    /// can-driver's receipts of the wheel commands: (command origin, received), in receive order.
    pub fn command_receipts(&self) -> &[CommandReceiptRecord] {
        &self.command_receipts
    }

    /// Samples recorded, all topics and receipts together.
    pub fn len(&self) -> usize {
        self.next_order as usize
    }

    /// True when nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.next_order == 0
    }

    /// Earliest and latest receive time of any sample (receipts: their `received_ns`), or
    /// `None` for an empty recording.
    pub fn time_span_ns(&self) -> Option<(u64, u64)> {
        let mut lo = u64::MAX;
        let mut hi = 0u64;
        let mut any = false;
        let mut see = |t: u64| {
            any = true;
            lo = lo.min(t);
            hi = hi.max(t);
        };
        macro_rules! each {
            ($($v:ident),*) => {$(
                if let (Some(a), Some(b)) = (self.$v.first(), self.$v.last()) {
                    see(a.recv_ns);
                    see(b.recv_ns);
                }
            )*};
        }
        each!(
            ground_truth,
            wheel_odometry,
            pose_estimate,
            nav_pose,
            laser_scan,
            landmark_map,
            path,
            goal,
            wheel_command,
            drive_status,
            occupancy_grid,
            safety_field,
            walker_truth
        );
        for r in &self.command_receipts {
            see(r.received_ns);
        }
        any.then_some((lo, hi))
    }

    /// Messages recorded per topic, by service name (receipts as `command_receipts`).
    pub fn counts(&self) -> Vec<(&'static str, usize)> {
        use agv_ipc_types::service::*;
        vec![
            (GROUND_TRUTH, self.ground_truth.len()),
            (WHEEL_ODOMETRY, self.wheel_odometry.len()),
            (POSE_ESTIMATE, self.pose_estimate.len()),
            (NAV_POSE, self.nav_pose.len()),
            (LASER_SCAN, self.laser_scan.len()),
            (LANDMARK_MAP, self.landmark_map.len()),
            (PATH, self.path.len()),
            (GOAL, self.goal.len()),
            (WHEEL_COMMAND, self.wheel_command.len()),
            (DRIVE_STATUS, self.drive_status.len()),
            (OCCUPANCY_GRID, self.occupancy_grid.len()),
            (SAFETY_FIELD, self.safety_field.len()),
            (WALKER_TRUTH, self.walker_truth.len()),
            ("command_receipts", self.command_receipts.len()),
        ]
    }
}

#[cfg(test)]
mod test {
    use agv_ipc_types::service;

    #[test]
    fn a_recording_counts_every_plain_channel_and_the_receipts() {
        let counts = super::Recording::new().counts();
        let mut names: Vec<&str> = counts.iter().map(|(n, _)| *n).collect();
        let mut expected: Vec<&str> = crate::foxglove::PLAIN.iter().map(|(t, _)| *t).collect();
        expected.push("command_receipts");
        names.sort_unstable();
        expected.sort_unstable();
        assert_eq!(names, expected);
        assert!(counts.iter().all(|(_, n)| *n == 0));
        assert!(!names.contains(&service::CAN_BUS));
    }
}
