//! The simulator's faults of its emulated hardware and their schedule, with no clock: the
//! simulator's loop feeds the time, the first goal and the drives' motor demands, and does
//! what the schedule returns.
//!
//! A fault is written `KIND[:ARG]@T[+D]` (the form `agv demo --fault` forwards to agv-sim in
//! `AGV_SIM_FAULTS`, comma separated):
//! - `drive-silent:right|left|both@T+D`: the drive's CAN transceiver is cut for D s: it sends
//!   nothing (no heartbeat, TPDO, EMCY) and hears nothing, while its own state machine runs on
//!   in time (its consumer-heartbeat watch of the master fires as configured by 0x1016 and
//!   0x6007, its command timeout stops its motor); then the link comes back.
//! - `scanner-drop@T`: the LMS151 closes its client's TCP connection.
//! - `nav200-garbage@T+D`: the NAV200 answers every request with random bytes for D s.
//!
//! T counts from the first goal the simulator sees on the bus ([`Origin::FirstGoal`], what
//! the demo's fault times mean) or from the simulator's start ([`Origin::Start`]).
//!
//! For a silent drive the schedule also watches what the two drives are commanded to (the
//! target each acts on: the 0x60FF it heard, zero after its own command timeout; a drive
//! braking in its quick stop counts as commanded 0; not the demand of its profile ramp,
//! which reaches 0 only at the end of the braking) and reports the first time both are 0
//! after the fault began, with each drive's own time: the fault campaign's "both wheels
//! commanded 0" figure.

//!
//! The grammar of a fault (`KIND[:ARG]@T[+D]`) is agv-world's [`agv_world::rig_fault`],
//! shared with `agv demo --fault`, which hands these faults to the simulator.

pub use agv_world::rig_fault::{DriveSet, Fault, FaultKind, FaultParseError, parse_list};

/// Where the fault times count from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Origin {
    /// The first goal the simulator sees on the bus.
    FirstGoal,
    /// The simulator's start (sim time 0).
    Start,
}

/// What happened, for the simulator to do and to report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Event {
    /// Index of the fault in the schedule.
    pub index: usize,
    /// The fault.
    pub fault: Fault,
    /// Sim time of the event, s.
    pub time_s: f64,
    /// What.
    pub what: EventKind,
}

/// What an [`Event`] is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EventKind {
    /// The fault begins now.
    Started,
    /// The fault ends now (a scanner drop has no end).
    Ended,
    /// Drive silent: both drives command their motors 0 now, `after_s` after the fault
    /// began; `drive_after_s`: each drive's first zero demand since then.
    WheelsCommandedZero {
        /// From the fault's start to both at 0, s.
        after_s: f64,
        /// Per drive (right, left), from the fault's start to its first zero demand, s.
        drive_after_s: [f64; 2],
    },
}

/// What the hardware is to be like at a time: the union of the active faults.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Effects {
    /// Per drive (right, left): its transceiver is cut.
    pub silent: [bool; 2],
    /// The NAV200 answers with random bytes.
    pub nav200_garbage: bool,
}

#[derive(Debug, Clone, Copy, Default)]
struct State {
    started: bool,
    ended: bool,
    /// Drive silent: each drive's first zero demand since the start (sim time), and
    /// whether "both zero" was reported.
    zero_s: [Option<f64>; 2],
    zero_reported: bool,
}

/// The schedule of the simulator's faults.
#[derive(Debug, Clone)]
pub struct Schedule {
    faults: Vec<Fault>,
    state: Vec<State>,
    origin_s: Option<f64>,
}

impl Schedule {
    /// The faults, their times counted from `origin`.
    pub fn new(faults: Vec<Fault>, origin: Origin) -> Self {
        Self {
            state: vec![State::default(); faults.len()],
            faults,
            origin_s: (origin == Origin::Start).then_some(0.0),
        }
    }

    /// No faults at all.
    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }

    /// The faults, in the order given.
    pub fn faults(&self) -> &[Fault] {
        &self.faults
    }

    /// The origin of the times, once known (sim time, s).
    pub fn origin_s(&self) -> Option<f64> {
        self.origin_s
    }

    /// True while the schedule waits for the first goal.
    pub fn waits_for_goal(&self) -> bool {
        self.origin_s.is_none() && !self.faults.is_empty()
    }

    /// A goal seen at sim time `now_s`: the first one fixes the origin; later ones do nothing.
    pub fn on_goal(&mut self, now_s: f64) {
        if self.origin_s.is_none() {
            self.origin_s = Some(now_s);
        }
    }

    /// Advances to sim time `now_s`: the faults that begin or end by now go to `out`, in the
    /// schedule's order. Call it at the start of each physics step, before the drives run.
    pub fn poll(&mut self, now_s: f64, out: &mut Vec<Event>) {
        let Some(origin) = self.origin_s else {
            return;
        };
        for (i, (f, st)) in self.faults.iter().zip(&mut self.state).enumerate() {
            let start = origin + f.at_s;
            let event = |what| Event {
                index: i,
                fault: *f,
                time_s: now_s,
                what,
            };
            if !st.started && now_s >= start {
                st.started = true;
                out.push(event(EventKind::Started));
                if f.kind == FaultKind::ScannerDrop {
                    st.ended = true;
                }
            }
            if st.started && !st.ended && now_s >= start + f.duration_s {
                st.ended = true;
                out.push(event(EventKind::Ended));
            }
        }
    }

    /// The drives' motor demands at sim time `now_s` (right, left; velocity units, 0 =
    /// commanded to stop): a silent drive's fault that now sees both wheels commanded 0 for
    /// the first time since it began goes to `out`. Call it after the drives ran.
    pub fn watch_demand(&mut self, now_s: f64, demand: [i32; 2], out: &mut Vec<Event>) {
        let Some(origin) = self.origin_s else {
            return;
        };
        for (i, (f, st)) in self.faults.iter().zip(&mut self.state).enumerate() {
            if !matches!(f.kind, FaultKind::DriveSilent(_)) || !st.started || st.zero_reported {
                continue;
            }
            let start = origin + f.at_s;
            for (z, d) in st.zero_s.iter_mut().zip(demand) {
                if z.is_none() && d == 0 {
                    *z = Some(now_s);
                }
            }
            if let [Some(r), Some(l)] = st.zero_s
                && demand == [0, 0]
            {
                st.zero_reported = true;
                out.push(Event {
                    index: i,
                    fault: *f,
                    time_s: now_s,
                    what: EventKind::WheelsCommandedZero {
                        after_s: now_s - start,
                        drive_after_s: [r - start, l - start],
                    },
                });
            }
        }
    }

    /// What the hardware is like now: the faults begun and not ended.
    pub fn effects(&self) -> Effects {
        let mut e = Effects::default();
        for (f, st) in self.faults.iter().zip(&self.state) {
            if !st.started || st.ended {
                continue;
            }
            match f.kind {
                FaultKind::DriveSilent(d) => {
                    for (s, m) in e.silent.iter_mut().zip(d.mask()) {
                        *s |= m;
                    }
                }
                FaultKind::Nav200Garbage => e.nav200_garbage = true,
                FaultKind::ScannerDrop => {}
            }
        }
        e
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn faults_parse_and_print_in_the_demos_form() {
        for (text, kind, at, d) in [
            (
                "drive-silent:left@8+2",
                FaultKind::DriveSilent(DriveSet::Left),
                8.0,
                2.0,
            ),
            (
                "drive-silent:right@0.5+1.5",
                FaultKind::DriveSilent(DriveSet::Right),
                0.5,
                1.5,
            ),
            (
                "drive-silent:both@3+0.25",
                FaultKind::DriveSilent(DriveSet::Both),
                3.0,
                0.25,
            ),
            ("scanner-drop@8", FaultKind::ScannerDrop, 8.0, 0.0),
            ("nav200-garbage@8+3", FaultKind::Nav200Garbage, 8.0, 3.0),
        ] {
            let f: Fault = text.parse().unwrap();
            assert_eq!(
                f,
                Fault {
                    kind,
                    at_s: at,
                    duration_s: d
                },
                "{text}"
            );
            assert_eq!(f.to_string(), text);
        }
        let list = parse_list("drive-silent:left@8+2, scanner-drop@9,").unwrap();
        assert_eq!(list.len(), 2);
        assert!(parse_list("").unwrap().is_empty());
        for bad in [
            "drive-silent@8+2",
            "drive-silent:middle@8+2",
            "drive-silent:left@8",
            "drive-silent:left@8+0",
            "drive-silent:left@8+-1",
            "scanner-drop@8+1",
            "scanner-drop:x@8",
            "nav200-garbage@8",
            "nav200-garbage@soon+3",
            "kill:estimator@8",
            "scanner-drop",
            "scanner-drop@inf",
        ] {
            let e = bad.parse::<Fault>().unwrap_err();
            assert!(e.to_string().contains(bad), "{e}");
        }
        assert!(parse_list("scanner-drop@1,bogus@2").is_err());
    }

    /// Steps a schedule in 1 ms steps from `from` to `to`, with the demands `demand(t)`.
    fn run(
        s: &mut Schedule,
        from: f64,
        to: f64,
        demand: impl Fn(f64) -> [i32; 2],
        out: &mut Vec<Event>,
    ) {
        let mut k = (from * 1000.0).round() as u64;
        while (k as f64) / 1000.0 < to {
            let t = k as f64 / 1000.0;
            s.poll(t, out);
            s.watch_demand(t, demand(t), out);
            k += 1;
        }
    }

    #[test]
    fn nothing_happens_before_the_first_goal_and_times_count_from_it() {
        let f: Fault = "drive-silent:left@2+1".parse().unwrap();
        let mut s = Schedule::new(vec![f], Origin::FirstGoal);
        assert!(s.waits_for_goal());
        let mut out = Vec::new();
        run(&mut s, 0.0, 5.0, |_| [100, 100], &mut out);
        assert!(out.is_empty(), "{out:?}");
        assert_eq!(s.effects(), Effects::default());
        s.on_goal(5.0);
        s.on_goal(6.0); // a resent goal does not move the origin
        assert_eq!(s.origin_s(), Some(5.0));
        run(&mut s, 5.0, 6.999, |_| [100, 100], &mut out);
        assert!(out.is_empty());
        run(&mut s, 6.999, 7.001, |_| [100, 100], &mut out);
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].what, EventKind::Started);
        assert!((out[0].time_s - 7.0).abs() < 1e-9);
        assert_eq!(s.effects().silent, [false, true]);
        out.clear();
        run(&mut s, 7.001, 9.0, |_| [100, 100], &mut out);
        assert_eq!(out.len(), 1, "{out:?}");
        assert_eq!(out[0].what, EventKind::Ended);
        assert!((out[0].time_s - 8.0).abs() < 1e-9);
        assert_eq!(s.effects(), Effects::default());
    }

    #[test]
    fn a_silent_drive_reports_when_both_wheels_are_commanded_zero() {
        let f: Fault = "drive-silent:left@1+2".parse().unwrap();
        let mut s = Schedule::new(vec![f], Origin::Start);
        let mut out = Vec::new();
        // The silent drive stops its motor 0.1 s in (its command timeout), the other one
        // when the master zeroes it 0.28 s in; the silent one's quick stop ramp commands a
        // little again in between (it is the first time both are 0 that counts).
        let demand = |t: f64| {
            let right = if t < 1.28 { 300 } else { 0 };
            let left = if t < 1.1 || (1.2..1.25).contains(&t) {
                50
            } else {
                0
            };
            [right, left]
        };
        run(&mut s, 0.0, 4.0, demand, &mut out);
        let zero: Vec<_> = out
            .iter()
            .filter_map(|e| match e.what {
                EventKind::WheelsCommandedZero {
                    after_s,
                    drive_after_s,
                } => Some((after_s, drive_after_s)),
                _ => None,
            })
            .collect();
        assert_eq!(zero.len(), 1, "{out:?}");
        let (after, per) = zero[0];
        assert!((after - 0.28).abs() < 1e-6, "{after}");
        assert!(
            (per[0] - 0.28).abs() < 1e-6 && (per[1] - 0.1).abs() < 1e-6,
            "{per:?}"
        );
        let kinds: Vec<_> = out.iter().map(|e| e.what).collect();
        assert!(matches!(kinds[0], EventKind::Started));
        assert!(matches!(kinds[2], EventKind::Ended));
    }

    #[test]
    fn faults_overlap_and_a_scanner_drop_is_one_event() {
        let faults =
            parse_list("nav200-garbage@1+3,scanner-drop@2,drive-silent:right@2.5+0.5").unwrap();
        let mut s = Schedule::new(faults, Origin::Start);
        let mut out = Vec::new();
        run(&mut s, 0.0, 2.6, |_| [1, 1], &mut out);
        assert_eq!(
            s.effects(),
            Effects {
                silent: [true, false],
                nav200_garbage: true
            }
        );
        run(&mut s, 2.6, 5.0, |_| [1, 1], &mut out);
        assert_eq!(s.effects(), Effects::default());
        let drop: Vec<_> = out.iter().filter(|e| e.index == 1).collect();
        assert_eq!(drop.len(), 1, "{out:?}");
        assert_eq!(drop[0].what, EventKind::Started);
        // The wheels were never commanded 0: no such report.
        assert!(
            !out.iter()
                .any(|e| matches!(e.what, EventKind::WheelsCommandedZero { .. }))
        );
        assert_eq!(out.iter().filter(|e| e.what == EventKind::Ended).count(), 2);
    }
}
