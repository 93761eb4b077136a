//! The loop helpers on a real bus (a private IPC domain): the ports, draining, the newest
//! sample, the publication counter.

use agv_ipc::{Bus, cleanup_domain};
use agv_ipc_types::WheelOdometry;
use agv_runtime::{advertise, count_publish, drain, newest, subscribe};
use agv_testkit::shm;

fn odometry(sync_counter: u32) -> WheelOdometry {
    WheelOdometry {
        sync_counter,
        ..Default::default()
    }
}

#[test]
fn drain_hands_over_every_sample_in_order_and_newest_counts_the_superseded() {
    let domain = format!("rtdrain{}", std::process::id());
    {
        let bus = Bus::open_in("runtime-drain", Some(&domain)).unwrap();
        let publisher = advertise::<WheelOdometry>(&bus).unwrap();
        let sub = subscribe::<WheelOdometry>(&bus).unwrap();
        let (mut published, mut publish_errors) = (0, 0);
        for k in 1..=3 {
            count_publish(
                publisher.publish(&odometry(k)),
                &mut published,
                &mut publish_errors,
            );
        }
        assert_eq!((published, publish_errors), (3, 0));

        let mut seen = Vec::new();
        let failed = drain(&sub, |s| seen.push(s.sync_counter));
        assert_eq!((seen, failed), (vec![1, 2, 3], 0));
        // Drained: nothing is left for a second drain.
        assert_eq!(drain(&sub, |_| panic!("a sample twice")), 0);

        for k in 4..=6 {
            publisher.publish(&odometry(k)).unwrap();
        }
        let (mut superseded, mut receive_errors) = (0, 0);
        let last = newest(&sub, &mut superseded, &mut receive_errors);
        assert_eq!(last.map(|s| s.sync_counter), Some(6));
        assert_eq!((superseded, receive_errors), (2, 0));
        assert!(newest(&sub, &mut superseded, &mut receive_errors).is_none());
        assert_eq!(superseded, 2);
    }
    let _ = cleanup_domain(Some(&domain));
    shm::assert_clean(&domain);
}
